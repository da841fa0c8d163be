//! `capflow render`: pictures of a run from the frames it keeps, drawn by wgpu without a browser.

use crate::cli::{FieldArg, RenderArgs};
use anyhow::Context;
use capflow_render::{Field, Renderer, Style};
use capflow_server::picture::{self, KeptFrames};
use std::path::Path;
use std::process::{Command, ExitCode};
use std::time::Instant;

/// The largest width or height asked for (pixels): 8K; the device may allow less, and says so.
pub const MAX_SIZE_PX: u32 = 8192;
/// The most pictures of one `--every` sequence.
const MAX_PICTURES: usize = 100_000;

/// The style the arguments ask for; exit code 2 with a message naming the option when one is out of range.
fn style(args: &RenderArgs) -> Result<Style, String> {
    for (name, v) in [("--width", Some(args.width)), ("--height", args.height)] {
        if let Some(v) = v.filter(|v| !(16..=MAX_SIZE_PX).contains(v)) {
            return Err(format!("{name} {v}: a picture is 16 to {MAX_SIZE_PX} pixels"));
        }
    }
    let range = match args.range.as_slice() {
        [] => None,
        [lo, hi] if lo.is_finite() && hi.is_finite() && lo < hi => Some([*lo, *hi]),
        r => return Err(format!("--range {r:?}: MIN,MAX, two finite numbers with MIN < MAX")),
    };
    Ok(Style {
        width_px: args.width,
        height_px: args.height,
        field: match args.field {
            FieldArg::Pressure => Field::Pressure,
            FieldArg::Speed => Field::Speed,
        },
        range,
        arrows: !args.no_arrows,
        tension: args.tension,
        ..Style::default()
    })
}

pub fn render(args: RenderArgs) -> anyhow::Result<ExitCode> {
    let style = match style(&args) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    if let Some(bad) = args.times.iter().find(|t| !t.is_finite() || **t < 0.0) {
        eprintln!("error: --times {bad}: times are seconds, 0 or more");
        return Ok(ExitCode::from(2));
    }
    if let Some(dt) = args.every.filter(|dt| !(dt.is_finite() && *dt > 0.0)) {
        eprintln!("error: --every {dt}: a step in seconds, above 0");
        return Ok(ExitCode::from(2));
    }
    let kept = match KeptFrames::open(&args.dir) {
        Ok(k) => k,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    let entries = kept.entries();
    let Some(last) = entries.last() else {
        eprintln!("error: {} keeps no frames yet", args.dir.display());
        return Ok(ExitCode::from(2));
    };
    eprintln!(
        "capflow render: {} kept frames, t = {:.4} to {:.4} s, {:.1} MB on disk",
        entries.len(),
        entries[0].time_s,
        last.time_s,
        kept.bytes() as f64 / 1e6
    );
    let renderer = Renderer::new().context("capflow render needs a graphics adapter")?;
    eprintln!("capflow render: drawing with {}", renderer.adapter());
    match args.every {
        Some(dt) => sequence(&renderer, &kept, &args, &style, dt, last.time_s),
        None => {
            let times = if args.times.is_empty() { vec![last.time_s] } else { args.times.clone() };
            let out = args.out.clone().unwrap_or_else(|| args.dir.join("filmstrip.png"));
            let start = Instant::now();
            let (image, drawn) = picture::filmstrip(&renderer, &kept, &times, &style).map_err(anyhow::Error::msg)?;
            std::fs::write(&out, image.png()?).with_context(|| format!("cannot write {}", out.display()))?;
            let shown: Vec<String> = drawn.iter().map(|t| format!("{t:.4}")).collect();
            println!(
                "{} ({} x {} px, frames at t = {} s) in {:.2} s",
                out.display(),
                image.width,
                image.height,
                shown.join(", "),
                start.elapsed().as_secs_f64()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// One picture every `dt` from 0 to `end_s`, on the scales of the whole sequence, into the folder `--out`; then
/// an MP4 of them where ffmpeg is installed.
fn sequence(
    renderer: &Renderer,
    kept: &KeptFrames,
    args: &RenderArgs,
    style: &Style,
    dt: f64,
    end_s: f64,
) -> anyhow::Result<ExitCode> {
    let count = (end_s / dt * (1.0 + 1e-9)).floor() as usize + 1;
    if count > MAX_PICTURES {
        eprintln!("error: --every {dt}: {count} pictures to t = {end_s} s; at most {MAX_PICTURES}");
        return Ok(ExitCode::from(2));
    }
    let out = args.out.clone().unwrap_or_else(|| args.dir.join("pictures"));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let start = Instant::now();
    let mut indices: Vec<usize> = (0..count).filter_map(|k| kept.nearest(k as f64 * dt)).collect();
    indices.dedup();
    let frames = indices.iter().map(|&i| kept.frame(i)).collect::<Result<Vec<_>, _>>().map_err(anyhow::Error::msg)?;
    let style = picture::shared_scales(&kept.mesh, &frames, style);
    for (k, f) in frames.iter().enumerate() {
        let image = renderer.render(&kept.mesh, f, &style)?.image;
        let path = out.join(format!("frame-{k:05}.png"));
        std::fs::write(&path, image.png()?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!(
        "{} pictures in {} ({:.2} s, {:.1} ms each)",
        frames.len(),
        out.display(),
        start.elapsed().as_secs_f64(),
        1e3 * start.elapsed().as_secs_f64() / frames.len().max(1) as f64
    );
    film(&out, args.fps);
    Ok(ExitCode::SUCCESS)
}

/// `run.mp4` of the numbered PNGs in `dir`, where ffmpeg is installed; says so when it is not.
fn film(dir: &Path, fps: u32) {
    let mp4 = dir.join("run.mp4");
    let status = Command::new("ffmpeg")
        .args(["-y", "-loglevel", "error", "-framerate", &fps.to_string(), "-i"])
        .arg(dir.join("frame-%05d.png"))
        // H.264 in yuv420p wants even sides.
        .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-pix_fmt", "yuv420p"])
        .arg(&mp4)
        .status();
    match status {
        Ok(s) if s.success() => println!("{}", mp4.display()),
        Ok(s) => eprintln!("capflow render: ffmpeg failed ({s}): no MP4; the PNGs are in {}", dir.display()),
        Err(_) => eprintln!(
            "capflow render: ffmpeg is not installed (Debian: apt-get install ffmpeg): no MP4; the PNGs are in {}",
            dir.display()
        ),
    }
}
