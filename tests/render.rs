//! Pictures drawn by wgpu without a browser (`capflow_render`, `capflow render`), checked at known points
//! against the frame's own numbers: the colour at an element's centre is the colour map's entry for the
//! streamed pressure there (with the capsule's jump inside it), membrane pixels lie on the membrane's points,
//! the walls are where the walls are, and the same frame drawn twice is the same bytes.
//!
//! They need a graphics adapter; on a machine without a GPU, Mesa's software Vulkan (Debian's
//! `mesa-vulkan-drivers` and `libvulkan1`, installed by `tests/install.sh`). Without one each test passes with
//! the line `render test skipped: ...`; `CAPFLOW_REQUIRE_GPU=1` (set by `.ci/run`) makes it fail instead.

mod common;

use capflow_render::colormap::{self, Map};
use capflow_render::{ChannelMesh, Frame, Picture, RenderError, Renderer, Style};
use capflow_server::picture;
use capflow_server::stream::{decode_frame, simulation_frame, MeshMessage};
use capflow_solver::run::Simulation;
use serde_json::json;
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

/// The renderer, or `None` (and a line saying why) where there is no adapter and none is required.
fn renderer() -> Option<&'static Renderer> {
    static R: OnceLock<Result<Renderer, String>> = OnceLock::new();
    let r = R.get_or_init(|| {
        // Mesa warns on stderr without a runtime directory.
        if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
            let dir = std::env::temp_dir().join(format!("capflow-xdg-{}", std::process::id()));
            let _ = std::fs::create_dir_all(&dir);
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            }
            // SAFETY: set once, before any other thread of this test binary reads the environment for Mesa.
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
        Renderer::new().map_err(|e| e.to_string())
    });
    match r {
        Ok(r) => Some(r),
        Err(e) if std::env::var_os("CAPFLOW_REQUIRE_GPU").is_some() => panic!("CAPFLOW_REQUIRE_GPU is set: {e}"),
        Err(e) => {
            eprintln!("render test skipped: {e}; run tests/install.sh");
            None
        }
    }
}

/// C4 at 0.3 s, squeezing into the throat, as the stream sends it: the renderer's mesh and frame.
fn c4() -> &'static (ChannelMesh, Frame) {
    static F: OnceLock<(ChannelMesh, Frame)> = OnceLock::new();
    F.get_or_init(|| {
        let mut s = common::scene_json("c4.json");
        common::set(&mut s, "numerics.end_time_s", json!(0.3));
        let mut sim = Simulation::new(common::scene(&s));
        sim.run(&mut [], None);
        let bytes = simulation_frame(&sim, 0, 60, 1.0, "running");
        let mesh = picture::channel_mesh(&MeshMessage::new("c4", &sim.problem().mesh));
        (mesh, picture::frame(&decode_frame(&bytes).unwrap()))
    })
}

fn rgb(p: [u8; 4]) -> [u8; 3] {
    [p[0], p[1], p[2]]
}

/// The pixel holding point `p` (mm).
fn pixel_at(picture: &Picture, p: [f32; 2]) -> [u8; 3] {
    let [x, y] = picture.layout.px(p);
    rgb(picture.image.pixel(x.floor() as u32, y.floor() as u32))
}

/// Whether `c` is `map`'s entry `index`, or a neighbour's: the GPU interpolates the value over the triangle in
/// `f32` and rounds it to an entry, so a value at an entry's edge may land on the next one.
fn is_entry(c: [u8; 3], map: Map, index: usize) -> bool {
    let table = colormap::table(map);
    (index.saturating_sub(1)..=(index + 1).min(255)).any(|k| table[k] == c)
}

/// Distance (pixels) from `p` to the closed polyline `pts`.
fn distance_to_polyline(p: [f32; 2], pts: &[[f32; 2]]) -> f32 {
    (0..pts.len())
        .map(|k| {
            let (a, b) = (pts[k], pts[(k + 1) % pts.len()]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy).max(1e-12)).clamp(0.0, 1.0);
            (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
        })
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn the_colour_at_an_elements_centre_is_the_colour_maps_for_its_streamed_pressure() {
    let Some(r) = renderer() else { return };
    let (mesh, frame) = c4();
    let capsule = &frame.capsules[0];
    let jump = f64::from(capsule.pressure_jump_pa.expect("C4 has a capsule pressure"));
    assert!(jump > 10.0, "C4's Laplace jump at 0.3 s: {jump} Pa");
    let centre = |e: usize| mesh.nodes_mm[mesh.elements[e][4]];
    let value = |e: usize| f64::from(frame.element_pressure_pa[3 * e]);
    // Elements wholly inside or wholly outside the membrane, by all nine nodes.
    let inside = |e: usize| {
        mesh.elements[e].iter().all(|&n| capflow_render::scale::inside(mesh.nodes_mm[n], &capsule.outline_mm))
    };
    let outside = |e: usize| {
        mesh.elements[e].iter().all(|&n| !capflow_render::scale::inside(mesh.nodes_mm[n], &capsule.outline_mm))
    };
    // A typed range holding the fluid's and the capsule's pressures, so both show apart on the map.
    let all: Vec<f64> = (0..mesh.elements.len()).map(value).collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max) + jump;
    let style = Style { width_px: 1800, range: Some([lo, hi]), arrows: false, ..Style::default() };
    let picture = r.render(mesh, frame, &style).unwrap();
    assert_eq!(picture.drawn.range, [lo, hi]);

    let ny = mesh.elements.len() / (mesh.columns / 2);
    let nx = mesh.columns / 2;
    let at = |ex: usize, ey: usize| ex + nx * ey;
    let throat = (0..nx).min_by(|&a, &b| {
        let w = |e: usize| (centre(at(e, ny - 1))[1]).abs();
        w(a).total_cmp(&w(b))
    });
    let mut checked = Vec::new();
    // The inlet's middle element, the throat's element next to the upper wall, and every element wholly inside
    // the capsule.
    for e in
        [at(0, ny / 2), at(throat.unwrap(), ny - 1)].into_iter().chain((0..mesh.elements.len()).filter(|&e| inside(e)))
    {
        let raised = if inside(e) { value(e) + jump } else { value(e) };
        assert!(inside(e) || outside(e), "element {e} is cut by the membrane");
        let index = colormap::index(raised, lo, hi);
        let got = pixel_at(&picture, centre(e));
        assert!(
            is_entry(got, Map::Viridis, index),
            "element {e} at {:?} mm: {got:?}, the map's entry {index} is {:?}",
            centre(e),
            colormap::table(Map::Viridis)[index]
        );
        checked.push((e, inside(e), index));
    }
    let inner: Vec<_> = checked.iter().filter(|c| c.1).collect();
    assert!(inner.len() >= 10, "{} elements wholly inside the capsule", inner.len());
    // Inside, the jump moves the colour: without it the entry would be lower by jump / (hi - lo) of the map.
    for (e, _, index) in &inner {
        assert!(*index >= colormap::index(value(*e), lo, hi) + 20, "element {e}: the jump is not drawn");
    }
}

#[test]
fn membrane_pixels_lie_on_the_membrane_and_the_walls_are_where_the_walls_are() {
    let Some(r) = renderer() else { return };
    let (mesh, frame) = c4();
    let picture = r.render(mesh, frame, &Style { width_px: 1600, arrows: false, ..Style::default() }).unwrap();
    let (img, layout) = (&picture.image, &picture.layout);
    let membrane = [0xc2, 0x18, 0x5b];
    let pts: Vec<[f32; 2]> = frame.capsules[0].outline_mm.iter().map(|&p| layout.px(p)).collect();
    let half = 0.5 * 1.6 * layout.unit;
    let mut on = 0;
    for y in 0..img.height {
        for x in 0..img.width {
            if rgb(img.pixel(x, y)) == membrane {
                on += 1;
                let d = distance_to_polyline([x as f32 + 0.5, y as f32 + 0.5], &pts);
                assert!(
                    d <= half + 0.75,
                    "a membrane pixel at ({x}, {y}) is {d} px from the membrane (half width {half})"
                );
            }
        }
    }
    // Every membrane point has a membrane pixel within a pixel and a half of it.
    for p in &pts {
        let near = (-2i32..=2).any(|dy| {
            (-2i32..=2).any(|dx| {
                let (x, y) = ((p[0] + dx as f32).floor() as u32, (p[1] + dy as f32).floor() as u32);
                rgb(img.pixel(x, y)) == membrane
            })
        });
        assert!(near, "no membrane pixel near the point at {p:?} px");
    }
    let perimeter: f32 = (0..pts.len())
        .map(|k| {
            let (a, b) = (pts[k], pts[(k + 1) % pts.len()]);
            (b[0] - a[0]).hypot(b[1] - a[1])
        })
        .sum();
    assert!(on as f32 >= perimeter, "{on} membrane pixels along {perimeter} px of membrane");

    // Walls: the middle of each wall band is the wall's grey; the axis is not.
    let wall = [0x8d, 0x93, 0x9a];
    let wall_mm = capflow_render::compose::WALL_MM;
    let [_, _, y_min, y_max] = mesh.bounds_mm();
    for (k, (&top, &bottom)) in mesh.top_wall_mm.iter().zip(&mesh.bottom_wall_mm).enumerate().step_by(7) {
        if k == 0 || k + 1 == mesh.top_wall_mm.len() {
            continue;
        }
        assert_eq!(
            pixel_at(&picture, [top[0], 0.5 * (top[1] + y_max + wall_mm)]),
            wall,
            "upper wall at x = {} mm",
            top[0]
        );
        assert_eq!(
            pixel_at(&picture, [bottom[0], 0.5 * (bottom[1] + y_min - wall_mm)]),
            wall,
            "lower wall at x = {} mm",
            bottom[0]
        );
        assert_ne!(pixel_at(&picture, [top[0], 0.0]), wall, "the axis at x = {} mm", top[0]);
    }
}

#[test]
fn a_membrane_coloured_by_tension_takes_each_segments_colour() {
    let Some(r) = renderer() else { return };
    let (mesh, frame) = c4();
    let style = Style { width_px: 1600, arrows: false, tension: true, ..Style::default() };
    let picture = r.render(mesh, frame, &style).unwrap();
    let [lo, hi] = picture.drawn.tension_range.expect("a tension range");
    let c = &frame.capsules[0];
    let n = c.outline_mm.len();
    let index = |k: usize| colormap::index(f64::from(c.tension_n_per_m[k % n]), lo, hi);
    // Segments are a few pixels long and the line's ends overlap its neighbours': the midpoint shows segment k
    // or one next to it.
    let matching = (0..n)
        .filter(|&k| {
            let (a, b) = (c.outline_mm[k], c.outline_mm[(k + 1) % n]);
            let got = pixel_at(&picture, [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]);
            [k + n - 1, k, k + 1].iter().any(|&j| is_entry(got, Map::Plasma, index(j)))
        })
        .count();
    assert!(matching as f64 >= 0.95 * n as f64, "{matching} of {n} segments show their tension's colour");
    assert!(hi - lo > 1e-4, "C4's tension varies round the membrane at 0.3 s: {lo}..{hi} N/m");
}

#[test]
fn the_same_frame_drawn_twice_is_the_same_bytes() {
    let Some(r) = renderer() else { return };
    let (mesh, frame) = c4();
    let style = Style { width_px: 1920, height_px: Some(540), tension: true, ..Style::default() };
    let a = r.render(mesh, frame, &style).unwrap();
    let b = r.render(mesh, frame, &style).unwrap();
    assert_eq!((a.image.width, a.image.height), (1920, 540));
    assert!(a.image.rgba == b.image.rgba, "two draws of one frame differ");
    assert_eq!(a.image.png().unwrap(), b.image.png().unwrap());
}

#[test]
fn sizes_beyond_the_device_and_frames_that_do_not_fit_their_mesh_are_refused() {
    let Some(r) = renderer() else { return };
    let (mesh, frame) = c4();
    let wide = Style { width_px: 100_000, ..Style::default() };
    assert!(matches!(r.render(mesh, frame, &wide), Err(RenderError::Size { width: 100_000, .. })));
    let mut short = frame.clone();
    short.pressure_pa.pop();
    let e = r.render(mesh, &short, &Style::default()).unwrap_err();
    assert!(e.to_string().contains("pressure_pa has"), "{e}");
}

fn capflow(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_capflow")).args(args).output().expect("run capflow")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("capflow-render-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn capflow_render_draws_a_filmstrip_and_a_sequence_from_a_runs_kept_frames() {
    let dir = temp_dir("cli");
    let run = dir.join("c4");
    let scene = common::root().join("assets/scenes/c4.json");
    let o =
        capflow(&["run", scene.to_str().unwrap(), "--out", run.to_str().unwrap(), "--end-time-s", "0.1", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // One frame per 10 ms of the scene's frame interval, the first and the last: 11.
    let kept = picture::KeptFrames::open(&run).unwrap();
    let times: Vec<f64> = kept.entries().iter().map(|e| e.time_s).collect();
    assert_eq!(times.len(), 11, "{times:?}");
    assert!((times[10] - 0.1).abs() < 1e-9 && times[0] == 0.0);
    // Refusals name the option and the limit, before any adapter is looked for.
    let o = capflow(&["render", run.to_str().unwrap(), "--width", "20000"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--width 20000: a picture is 16 to 8192 pixels"));
    let o = capflow(&["render", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("scene.json"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = capflow(&[
        "run",
        scene.to_str().unwrap(),
        "--out",
        dir.join("bare").to_str().unwrap(),
        "--end-time-s",
        "0.01",
        "--quiet",
        "--no-frames",
    ]);
    assert!(o.status.success());
    let o = capflow(&["render", dir.join("bare").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no kept frames (frames.bin)"));

    // No adapter among the backends allowed (wgpu's WGPU_BACKEND; no Metal on this system): the error names the
    // packages that provide one.
    let o = Command::new(env!("CARGO_BIN_EXE_capflow"))
        .args(["render", run.to_str().unwrap()])
        .env("WGPU_BACKEND", "metal")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("no graphics adapter found") && stderr.contains("mesa-vulkan-drivers"), "{stderr}");

    if renderer().is_none() {
        return;
    }
    let fig = dir.join("fig.png");
    let o = capflow(&[
        "render",
        run.to_str().unwrap(),
        "--times",
        "0,0.049,0.1",
        "--out",
        fig.to_str().unwrap(),
        "--width",
        "800",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("frames at t = 0.0000, 0.0500, 0.1000 s"), "{stdout}");
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&fig).unwrap()));
    let info = decoder.read_info().unwrap().info().clone();
    let panel = capflow_render::Layout::new(&kept.mesh, 800, None).height;
    assert_eq!((info.width, info.height), (800, 3 * panel));

    let seq = dir.join("seq");
    let o = capflow(&[
        "render",
        run.to_str().unwrap(),
        "--every",
        "0.05",
        "--out",
        seq.to_str().unwrap(),
        "--width",
        "320",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in 0..3 {
        assert!(seq.join(format!("frame-{k:05}.png")).exists(), "frame {k}");
    }
    assert!(!seq.join("frame-00003.png").exists());
    // The film: with ffmpeg (tests/install.sh installs it) an MP4 of the pictures; without it, a line saying so.
    let has_ffmpeg = Command::new("ffmpeg").arg("-version").output().is_ok_and(|o| o.status.success());
    if has_ffmpeg {
        let mp4 = std::fs::read(seq.join("run.mp4")).expect("run.mp4");
        assert_eq!(&mp4[4..8], b"ftyp", "an MP4 starts with its ftyp box");
    } else {
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("ffmpeg is not installed"),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
