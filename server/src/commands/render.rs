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
            let (image, drawn) = picture::filmstrip(&renderer, &kept, &times, &style, !args.per_frame_scale)
                .map_err(anyhow::Error::msg)?;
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
    let style = if args.per_frame_scale { style.clone() } else { picture::shared_scales(&kept.mesh, &frames, style) };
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

/// `capflow bench render`: C4's second simulated once with its frames kept (one per 10 ms, 101), then one frame
/// drawn `repeats` times at `width x height` (the triangles, the whole draw with read-back, the PNG), and 100
/// frames drawn and encoded in a row.
pub fn bench(width: u32, height: u32, repeats: usize) -> anyhow::Result<ExitCode> {
    use capflow_render::compose::{compose, Layout};
    use capflow_server::runs::history::FrameKeeper;
    use capflow_solver::run::Simulation;
    if !(16..=MAX_SIZE_PX).contains(&width) || !(16..=MAX_SIZE_PX).contains(&height) {
        eprintln!("error: --width {width} --height {height}: a picture is 16 to {MAX_SIZE_PX} pixels");
        return Ok(ExitCode::from(2));
    }
    let dir = std::env::temp_dir().join(format!("capflow-bench-render-{}", std::process::id()));
    let scene = capflow_solver::scene::Scene::from_json_str(capflow_server::assets::C4_SCENE)?;
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join("scene.json"), scene.to_json_pretty())?;
    eprintln!("capflow bench render: simulating C4 (1 s) to keep its frames");
    let mut sim = Simulation::new(scene);
    let mut keeper = FrameKeeper::open(&dir, &sim, false)?;
    sim.run(&mut [&mut keeper], None);
    let kept = KeptFrames::open(&dir).map_err(anyhow::Error::msg)?;
    let renderer = Renderer::new().context("capflow bench render needs a graphics adapter")?;
    let entries = kept.entries();
    // The frame at the peak's time: the capsule in the throat, the most membrane points.
    let peak = kept.nearest(0.365).unwrap_or(0);
    let frame = kept.frame(peak).map_err(anyhow::Error::msg)?;
    let style = Style { width_px: width, height_px: Some(height), tension: true, ..Style::default() };
    let (mut compose_s, mut draw_s, mut png_s) = (Vec::new(), Vec::new(), Vec::new());
    let mut triangles = 0;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let layout = Layout::new(&kept.mesh, width, Some(height));
        let (layers, _) = compose(&kept.mesh, &frame, &style, &layout);
        compose_s.push(t.elapsed().as_secs_f64());
        triangles = (layers.base.vertices.len()
            + layers.overlay.vertices.len()
            + layers.masked.iter().map(|(a, b)| a.vertices.len() + b.vertices.len()).sum::<usize>())
            / 3;
        let t = Instant::now();
        let picture = renderer.render(&kept.mesh, &frame, &style)?;
        draw_s.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let png = picture.image.png()?;
        png_s.push(t.elapsed().as_secs_f64());
        std::hint::black_box(png);
    }
    let frames: Vec<_> =
        (0..100.min(entries.len())).map(|k| kept.frame(k)).collect::<Result<_, _>>().map_err(anyhow::Error::msg)?;
    let shared = picture::shared_scales(&kept.mesh, &frames, &style);
    let t = Instant::now();
    let mut png_bytes = 0;
    for f in &frames {
        png_bytes += renderer.render(&kept.mesh, f, &shared)?.image.png()?.len();
    }
    let sequence_s = t.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);

    let stats = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (1e3 * v[0], 1e3 * v[v.len() / 2])
    };
    outln!(
        "Pictures on {} ({} x {} px, C4 at t = {:.3} s: {} triangles)\n",
        renderer.adapter(),
        width,
        height,
        frame.time_s,
        triangles
    );
    outln!("| step | fastest (ms) | median (ms) |");
    outln!("|---|---|---|");
    for (name, v) in [
        ("triangles (CPU: layout, field, jump, overlay)", &mut compose_s),
        ("render: triangles, draw, read back", &mut draw_s),
        ("PNG encoding", &mut png_s),
    ] {
        let (fast, median) = stats(v);
        outln!("| {name} | {fast:.1} | {median:.1} |");
    }
    outln!(
        "\n{} frames of C4's second drawn and encoded in {:.2} s: {:.1} ms a frame, {:.1} frames/s, {:.0} kB of PNG a frame; {:.1} MB of kept frames ({} frames).",
        frames.len(),
        sequence_s,
        1e3 * sequence_s / frames.len().max(1) as f64,
        frames.len() as f64 / sequence_s,
        png_bytes as f64 / frames.len().max(1) as f64 / 1e3,
        kept.bytes() as f64 / 1e6,
        entries.len()
    );
    Ok(ExitCode::SUCCESS)
}
