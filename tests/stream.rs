//! The websocket stream against a real server on a loopback port: the mesh once, then binary frames whose
//! layout matches the mesh and whose time increases, status messages as the run changes, the current frame at
//! once for a late client, and a client that never reads does not keep the solver from finishing.

use capflow_server::app::{self, AppState};
use capflow_server::runs::request::parse_submission;
use capflow_server::runs::RunManager;
use capflow_server::stream::{decode_frame, DecodedFrame};
use futures_util::StreamExt;
use serde_json::Value;
use std::future::IntoFuture;
use std::net::SocketAddr;
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

type Socket = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn server(name: &str) -> (SocketAddr, RunManager) {
    server_with(name, 2).await
}

/// A server on a loopback port running at most `max_runs` runs at once.
async fn server_with(name: &str, max_runs: usize) -> (SocketAddr, RunManager) {
    let dir = std::env::temp_dir().join(format!("capflow-stream-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let manager = RunManager::open(&dir, max_runs).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(axum::serve(listener, app::router(AppState::new(manager.clone()))).into_future());
    (addr, manager)
}

fn submit(manager: &RunManager, body: &str) -> String {
    manager.submit(parse_submission(body).unwrap()).unwrap().id
}

async fn connect(addr: SocketAddr, id: &str) -> Socket {
    tokio_tungstenite::connect_async(format!("ws://{addr}/api/runs/{id}/stream")).await.unwrap().0
}

enum Msg {
    Mesh(Value),
    Frame(DecodedFrame),
    Status(Value),
}

async fn next(ws: &mut Socket) -> Msg {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(120), ws.next())
            .await
            .expect("a message within 2 minutes")
            .expect("the stream is open")
            .unwrap();
        match m {
            Message::Binary(b) => return Msg::Frame(decode_frame(&b).unwrap()),
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                return match v["type"].as_str().unwrap() {
                    "mesh" => Msg::Mesh(v),
                    "status" => Msg::Status(v),
                    other => panic!("unexpected message type {other}: {v}"),
                };
            }
            _ => continue,
        }
    }
}

async fn mesh(ws: &mut Socket) -> Value {
    match next(ws).await {
        Msg::Mesh(m) => m,
        _ => panic!("the first message is the mesh"),
    }
}

fn is_final(status: &str) -> bool {
    !matches!(status, "queued" | "running" | "paused" | "stopping")
}

/// Every frame until the run's final status message.
async fn frames_to_the_end(ws: &mut Socket) -> (Vec<DecodedFrame>, Value) {
    let mut frames = Vec::new();
    loop {
        match next(ws).await {
            Msg::Frame(f) => frames.push(f),
            Msg::Status(s) if is_final(s["status"].as_str().unwrap()) => return (frames, s),
            Msg::Status(_) => {}
            Msg::Mesh(_) => panic!("the mesh is sent once"),
        }
    }
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// Shoelace area of an interleaved (x, y) polygon.
fn polygon_area(xy: &[f32]) -> f64 {
    let n = xy.len() / 2;
    (0..n)
        .map(|k| {
            let (a, b) = (k, (k + 1) % n);
            f64::from(xy[2 * a]) * f64::from(xy[2 * b + 1]) - f64::from(xy[2 * b]) * f64::from(xy[2 * a + 1])
        })
        .sum::<f64>()
        / 2.0
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_mesh_once_then_frames_that_fit_it_and_advance_in_time() {
    let (addr, manager) = server("frames").await;
    let id = submit(&manager, r#"{"end_time_s": 0.05}"#);
    let mut ws = connect(addr, &id).await;
    let started = Instant::now();

    let m = mesh(&mut ws).await;
    assert_eq!(
        (m["run"].as_str(), m["length_mm"].as_f64(), m["height_mm"].as_f64()),
        (Some(id.as_str()), Some(4.5), Some(1.0))
    );
    let (columns, rows) = (m["node_columns"].as_u64().unwrap() as usize, m["node_rows"].as_u64().unwrap() as usize);
    assert_eq!((columns, rows), (2 * 52 + 1, 2 * 13 + 1), "the paper mesh, biquadratic");
    let nodes = numbers(&m["nodes_mm"]);
    let n = columns * rows;
    assert_eq!(nodes.len(), 2 * n);
    let elements = m["elements"].as_array().unwrap();
    assert_eq!(elements.len(), 52 * 13);
    assert!(elements.iter().all(|e| e.as_array().unwrap().len() == 9
        && e.as_array().unwrap().iter().all(|k| (k.as_u64().unwrap() as usize) < n)));
    // Node (i, j) is i + columns j, j from the bottom wall: the first element's corners 0, 2, 8, 6.
    let corner = |k: usize| elements[0][k].as_u64().unwrap() as usize;
    assert_eq!([corner(0), corner(2), corner(6), corner(8)], [0, 2, 2 * columns, 2 * columns + 2]);
    let (top, bottom) = (m["walls"]["top"].as_array().unwrap(), m["walls"]["bottom"].as_array().unwrap());
    assert_eq!((top.len(), bottom.len()), (columns, columns));
    let y = |p: &Value| p[1].as_f64().unwrap();
    assert!((y(&top[0]) - 0.5).abs() < 1e-6 && (y(&bottom[0]) + 0.5).abs() < 1e-6);
    // The walls follow the raised-cosine throat of the scene (alpha = 0.43, centre 1.5 mm, length 1 mm).
    let half_height = |x: f64| {
        let s = (x - 1.5) / 1.0;
        if s.abs() >= 0.5 {
            0.5
        } else {
            0.5 * (1.0 - (1.0 - 0.43) / 2.0 * (1.0 + (2.0 * std::f64::consts::PI * s).cos()))
        }
    };
    for (t, b) in top.iter().zip(bottom) {
        let x = t[0].as_f64().unwrap();
        assert_eq!(x, b[0].as_f64().unwrap());
        assert!((y(t) - half_height(x)).abs() < 1e-6 && (y(b) + half_height(x)).abs() < 1e-6, "x = {x}");
    }
    let narrowest = top.iter().map(y).fold(f64::MAX, f64::min);
    assert!(narrowest < 0.43 * 0.5 + 1e-3, "{narrowest}");

    let (frames, last_status) = frames_to_the_end(&mut ws).await;
    let wall = started.elapsed().as_secs_f64();
    assert_eq!(last_status["status"], "completed", "{last_status}");
    assert_eq!(last_status["run"], id.as_str());
    assert!(frames.len() >= 3, "{} frames", frames.len());
    assert!(frames.len() as f64 <= 30.0 * wall + 3.0, "{} frames in {wall} s: more than 30 per second", frames.len());
    let times: Vec<f64> = frames.iter().map(|f| f.header.time_s).collect();
    assert!(times.windows(2).all(|w| w[1] > w[0]), "{times:?}");
    // Each frame carries the solver's wall time so far (the page's simulated seconds per wall second): it grows,
    // and no frame claims more than the test has waited.
    let walls: Vec<f64> = frames.iter().map(|f| f.header.wall_time_s).collect();
    assert!(walls.windows(2).all(|w| w[1] >= w[0]) && walls[1..].iter().all(|w| *w > 0.0), "{walls:?}");
    assert!(*walls.last().unwrap() <= wall, "{walls:?} after {wall} s");
    assert!(frames.windows(2).all(|w| w[1].header.seq > w[0].header.seq));
    let last = frames.last().unwrap();
    assert_eq!(last.header.status, "completed");
    assert!((last.header.time_s - 0.05).abs() < 1e-9);
    assert_eq!(last.header.step, last_status["steps"].as_u64().unwrap());

    for f in &frames[1..] {
        let names: Vec<&str> = f.header.arrays.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(
            names,
            ["pressure_pa", "velocity_mm_per_s", "element_pressure_pa", "capsule1_mm", "capsule1_tension_n_per_m"]
        );
        let (p, u, c) =
            (f.array("pressure_pa").unwrap(), f.array("velocity_mm_per_s").unwrap(), f.array("capsule1_mm").unwrap());
        assert_eq!((p.len(), u.len()), (n, 2 * n));
        let capsule = &f.header.capsules[0];
        assert_eq!((f.header.capsules.len(), capsule.capsule), (1, 1), "the scene's one capsule, numbered 1");
        assert_eq!(c.len(), 2 * capsule.points);
        // The inlet carries the parabola of the mean inflow velocity V: u = 1.5 V (1 - (y/h)^2).
        let v = f.header.inflow_velocity_mm_per_s;
        assert!(v > 0.0);
        for j in 0..rows {
            let k = columns * j;
            let s = nodes[2 * k + 1] / 0.5;
            let exact = 1.5 * v * (1.0 - s * s);
            assert!(
                (f64::from(u[2 * k]) - exact).abs() < 1e-5 * v.max(1e-3),
                "inlet node {j}: {} vs {exact}",
                u[2 * k]
            );
            assert!(f64::from(u[2 * k + 1]).abs() < 1e-6);
        }
        // The walls do not slip.
        assert!((0..columns).all(|i| u[2 * i] == 0.0 && u[2 * (i + columns * (rows - 1))] == 0.0));
        // The nodal pressure falls from inlet to outlet by about the pressure drop of the header.
        let mean = |i: usize| (0..rows).map(|j| f64::from(p[i + columns * j])).sum::<f64>() / rows as f64;
        let dp = mean(0) - mean(columns - 1);
        assert!((dp / f.header.pressure_drop_pa - 1.0).abs() < 0.05, "{dp} vs {}", f.header.pressure_drop_pa);
        // The capsule's outline and its diagnostics agree: area (counter-clockwise, so positive), centroid.
        let area = polygon_area(c);
        assert!((area - capsule.area_mm2).abs() < 1e-5, "{area} vs {}", capsule.area_mm2);
        let r = 0.35;
        let exact = capsule.points as f64 / 2.0 * r * r * (2.0 * std::f64::consts::PI / capsule.points as f64).sin();
        assert!((area - exact).abs() < 1e-2 * exact, "{area} vs {exact}");
        // The centroid of the enclosed region (not the points' mean: the points are spaced unevenly where the
        // membrane has been refined), from the streamed f32 outline: equal to the f32 rounding's 1e-6 mm or so.
        let n = capsule.points;
        let cx = (0..n)
            .map(|k| {
                let (a, b) = (k, (k + 1) % n);
                let [xa, ya, xb, yb] = [c[2 * a], c[2 * a + 1], c[2 * b], c[2 * b + 1]].map(f64::from);
                (xa + xb) * (xa * yb - xb * ya)
            })
            .sum::<f64>()
            / (6.0 * area);
        assert!((cx - capsule.centroid_mm[0]).abs() < 1e-4, "{cx} vs {:?}", capsule.centroid_mm);
        assert!(capsule.pressure_inside_pa.is_none() || capsule.pressure_inside_pa.unwrap().is_finite());
        // One tension per segment, within the header's range, which they make; the paper's law T = E |dX/ds0|, with
        // E = 0.01 N/m, is positive, and the stretch stays well below tenfold.
        let tension = f.array("capsule1_tension_n_per_m").unwrap();
        assert_eq!(tension.len(), capsule.points);
        let (lo, hi) = tension.iter().fold((f64::MAX, f64::MIN), |(a, b), &t| (a.min(t.into()), b.max(t.into())));
        assert!((lo - capsule.tension_min_n_per_m).abs() < 1e-9 && (hi - capsule.tension_max_n_per_m).abs() < 1e-9);
        assert!(lo > 0.0 && hi < 0.1, "{lo} to {hi} N/m");
        // The element pressures are the solver's own field: each element's linear pressure evaluated at its nodes
        // and averaged over the elements around each node, plus the capsule's jump p_c at the nodes inside its
        // outline, is the nodal pressure, to the f32 rounding of the values sent.
        let ep = f.array("element_pressure_pa").unwrap();
        assert_eq!(ep.len(), 3 * elements.len());
        let jump = capsule.pressure_jump_pa.expect("the capsule's pressure");
        let n_nodes = nodes.len() / 2;
        let (mut sum, mut count) = (vec![0.0f64; n_nodes], vec![0.0f64; n_nodes]);
        for (e, element) in elements.iter().enumerate() {
            let node = |k: usize| element[k].as_u64().unwrap() as usize;
            let centre = node(4);
            for k in 0..9 {
                let m = node(k);
                let (dx, dy) = (nodes[2 * m] - nodes[2 * centre], nodes[2 * m + 1] - nodes[2 * centre + 1]);
                let [c, gx, gy] = [ep[3 * e], ep[3 * e + 1], ep[3 * e + 2]].map(f64::from);
                sum[m] += c + gx * dx + gy * dy;
                count[m] += 1.0;
            }
        }
        let scale = p.iter().map(|v| f64::from(v.abs())).fold(1.0, f64::max);
        let mut inside = 0;
        for k in 0..n_nodes {
            let within = inside_polygon(nodes[2 * k], nodes[2 * k + 1], c);
            inside += usize::from(within);
            let expected = sum[k] / count[k] + if within { jump } else { 0.0 };
            assert!((expected - f64::from(p[k])).abs() < 1e-5 * scale, "node {k}: {expected} vs {}", p[k]);
        }
        assert!(inside > 20, "{inside} nodes inside the capsule");
    }
}

/// Even-odd point-in-polygon test on an interleaved (x, y) outline (mm).
fn inside_polygon(x: f64, y: f64, xy: &[f32]) -> bool {
    let n = xy.len() / 2;
    let mut inside = false;
    for k in 0..n {
        let m = (k + n - 1) % n;
        let [xk, yk, xm, ym] = [xy[2 * k], xy[2 * k + 1], xy[2 * m], xy[2 * m + 1]].map(f64::from);
        if (yk > y) != (ym > y) && x < (xm - xk) * (y - yk) / (ym - yk) + xk {
            inside = !inside;
        }
    }
    inside
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn status_messages_follow_pause_resume_and_stop_and_late_clients_get_the_current_frame() {
    let (addr, manager) = server("status").await;
    let id = submit(&manager, r#"{"end_time_s": 5}"#);
    let mut ws = connect(addr, &id).await;
    mesh(&mut ws).await;
    // Wait for frames past the first steps.
    loop {
        if let Msg::Frame(f) = next(&mut ws).await {
            if f.header.step >= 2 {
                break;
            }
        }
    }
    manager.pause(&id).unwrap();
    let mut paused_frame = None;
    loop {
        match next(&mut ws).await {
            Msg::Status(s) if s["status"] == "paused" => break,
            Msg::Frame(f) => paused_frame = Some(f),
            _ => {}
        }
    }
    // While paused, a new client gets the mesh, then at once the frame the run is paused at, then the status.
    let paused_at = manager.get(&id).unwrap().info();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let paused_at_steps = manager.get(&id).unwrap().info().steps;
    let mut late = connect(addr, &id).await;
    mesh(&mut late).await;
    let Msg::Frame(current) = next(&mut late).await else { panic!("the current frame comes right after the mesh") };
    assert_eq!(current.header.step, paused_at_steps, "paused at {paused_at:?}");
    let Msg::Status(s) = next(&mut late).await else { panic!("then the status") };
    assert_eq!(s["status"], "paused");
    assert_eq!(s["steps"].as_u64().unwrap(), paused_at_steps);
    if let Some(f) = paused_frame {
        assert!(f.header.step <= paused_at_steps);
    }

    manager.resume(&id).unwrap();
    loop {
        if let Msg::Status(s) = next(&mut ws).await {
            assert_eq!(s["status"], "running");
            break;
        }
    }
    let mut moved = false;
    while !moved {
        if let Msg::Frame(f) = next(&mut ws).await {
            moved = f.header.step > paused_at_steps;
        }
    }
    manager.stop(&id).unwrap();
    let (frames, last) = frames_to_the_end(&mut ws).await;
    assert_eq!(last["status"], "stopped");
    assert!(last["reason"].as_str().unwrap().contains("stopped on request"));
    assert_eq!(
        frames.last().map(|f| f.header.status.as_str()),
        Some("stopped"),
        "the last frame comes before the final status"
    );
    let (late_frames, late_last) = frames_to_the_end(&mut late).await;
    assert_eq!(late_last["status"], "stopped");
    assert!(!late_frames.is_empty());
    // A client connecting to a finished run gets the mesh, the last frame and the final status.
    let mut after = connect(addr, &id).await;
    mesh(&mut after).await;
    let Msg::Frame(f) = next(&mut after).await else { panic!("the last frame") };
    assert_eq!((f.header.status.as_str(), f.header.step), ("stopped", last["steps"].as_u64().unwrap()));
    let Msg::Status(s) = next(&mut after).await else { panic!("the final status") };
    assert_eq!(s["status"], "stopped");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_never_reads_does_not_keep_the_solver_from_finishing() {
    let (addr, manager) = server("stalled").await;
    // Cheap steps (Stokes, fixed step: the LU is reused), so frames are built at the full 30 per second, on
    // the finer mesh so that they are large (136 kB): more than the 4 MiB the kernel may buffer in all.
    let mut scene: Value = serde_json::from_str(capflow_server::assets::NO_CAPSULE_SCENE).unwrap();
    scene["fluid"]["model"] = "stokes".into();
    scene["numerics"]["mesh"] = serde_json::json!({"resolution": "paper-x2"});
    scene["numerics"]["time_step"] = serde_json::json!({"kind": "fixed", "dt_s": 0.001});
    scene["numerics"]["end_time_s"] = 0.25.into();
    let id = submit(&manager, &scene.to_string());
    // A 4 kB receive buffer: the server's sends to this client block after a frame or two.
    let socket = tokio::net::TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let stream = socket.connect(addr).await.unwrap();
    let url = format!("ws://{addr}/api/runs/{id}/stream");
    let (mut stalled, _) =
        tokio_tungstenite::client_async(url, tokio_tungstenite::MaybeTlsStream::Plain(stream)).await.unwrap();
    let run = manager.get(&id).unwrap();
    let state = run.wait_until_final(Duration::from_secs(300)).await;
    assert_eq!(state.as_str(), "completed", "{:?}", run.info());
    assert_eq!(run.info().steps, 250);
    let built = run.frames().borrow().as_ref().unwrap().seq + 1;
    // Now it reads: what was buffered, then the latest frame; it never had every frame queued for it.
    let mut received = 0;
    let mut last = None;
    loop {
        match next(&mut stalled).await {
            Msg::Frame(f) => {
                received += 1;
                last = Some(f);
            }
            Msg::Status(s) if is_final(s["status"].as_str().unwrap()) => break,
            _ => {}
        }
    }
    let last = last.unwrap();
    assert_eq!((last.header.status.as_str(), last.header.seq), ("completed", built - 1));
    eprintln!("the client that did not read received {received} of {built} frames");
    assert!(received < built, "received {received} of {built} frames: the slow client should have skipped some");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unknown_run_has_no_stream() {
    let (addr, _manager) = server("unknown").await;
    let e = tokio_tungstenite::connect_async(format!("ws://{addr}/api/runs/r-424242/stream")).await.unwrap_err();
    match e {
        tokio_tungstenite::tungstenite::Error::Http(response) => assert_eq!(response.status(), 404),
        other => panic!("expected an HTTP 404, got {other}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_membrane_moves_with_the_flow() {
    let (addr, manager) = server("moves").await;
    let id = submit(&manager, r#"{"end_time_s": 0.2}"#);
    let mut ws = connect(addr, &id).await;
    mesh(&mut ws).await;
    let (frames, last) = frames_to_the_end(&mut ws).await;
    assert_eq!(last["status"], "completed");
    let (first, end) = (&frames[0], frames.last().unwrap());
    let (a, b) = (first.header.capsules[0].centroid_mm, end.header.capsules[0].centroid_mm);
    // Carried downstream along the axis: 0.2 s at a mean speed of ~2 mm/s moves it ~0.1 mm or more.
    assert!(b[0] - a[0] > 0.05, "centroid {a:?} -> {b:?}");
    assert!(b[1].abs() < 1e-3, "it stays on the axis: {b:?}");
    let (p, q) = (first.array("capsule1_mm").unwrap(), end.array("capsule1_mm").unwrap());
    assert!(p.len() != q.len() || p.iter().zip(q).any(|(x, y)| (x - y).abs() > 1e-3), "the outline changed");
    // Its area is conserved by the incompressible flow to within a fraction of a percent.
    let (a0, a1) = (first.header.capsules[0].area_mm2, end.header.capsules[0].area_mm2);
    assert!((a1 / a0 - 1.0).abs() < 5e-3, "{a0} -> {a1}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_of_the_steady_straight_channel_carries_poiseuille_flow() {
    let (addr, manager) = server("poiseuille").await;
    let scene = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/scenes/straight.json"),
    )
    .unwrap();
    let id = submit(&manager, &scene);
    let mut ws = connect(addr, &id).await;
    let m = mesh(&mut ws).await;
    let nodes = numbers(&m["nodes_mm"]);
    let (frames, last) = frames_to_the_end(&mut ws).await;
    assert_eq!(last["status"], "completed", "{last}");
    // One steady solve at t = 0, so every frame is that solution.
    let f = frames.last().unwrap();
    assert_eq!((f.header.step, f.header.time_s, f.header.status.as_str()), (1, 0.0, "completed"));
    let (p, u) = (f.array("pressure_pa").unwrap(), f.array("velocity_mm_per_s").unwrap());
    assert_eq!((2 * p.len(), u.len()), (nodes.len(), nodes.len()));
    // Plane Poiseuille flow, which the Q2/P1 elements hold exactly (tests/cli.rs finds it to 1e-14 in the VTK
    // file's f64): u = 1.5 V (1 - (2y/H)^2) with V = q/H = 2.0845 mm/s, v = 0, and p = dp (1 - x/L) with
    // dp = 12 mu q L / H^3 and p = 0 at the outlet. The frame's arrays are f32, whose rounding is below 6e-8 of
    // each value: tolerances of 1e-7 of the largest speed and of dp.
    let (h, l, v) = (1.0, 4.5, 2.0845);
    let dp = 12.0 * 1e-3 * 2.0845e-6 * 4.5e-3 / 1e-9;
    for k in 0..p.len() {
        let (x, y) = (nodes[2 * k], nodes[2 * k + 1]);
        let s = 2.0 * y / h;
        let exact = 1.5 * v * (1.0 - s * s);
        assert!((f64::from(u[2 * k]) - exact).abs() < 1e-7 * 1.5 * v, "node {k} ({x}, {y}): u {} vs {exact}", u[2 * k]);
        assert!(f64::from(u[2 * k + 1]).abs() < 1e-7 * 1.5 * v, "node {k}: v {}", u[2 * k + 1]);
        let exact = dp * (1.0 - x / l);
        assert!((f64::from(p[k]) - exact).abs() < 1e-7 * dp, "node {k} ({x}, {y}): p {} vs {exact}", p[k]);
    }
    assert!((f.header.pressure_drop_pa - dp).abs() < 1e-8 * dp, "header dp {}", f.header.pressure_drop_pa);
    assert!((f.header.inflow_velocity_mm_per_s - v).abs() < 1e-12);
    // The header's dp is the run's log row of the same step (written with 10 digits).
    let log = std::fs::read_to_string(manager.data_dir().join(&id).join("log.csv")).unwrap();
    let row: Vec<&str> = log.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row[1], "1", "{log}");
    let logged: f64 = row[4].parse().unwrap();
    assert!(
        (f.header.pressure_drop_pa - logged).abs() < 1e-9 * dp,
        "header {} vs log {logged}",
        f.header.pressure_drop_pa
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_says_what_it_does_before_its_first_step() {
    // On the finest meshes the set-up and the first step take seconds (23 s on paper-x4) with nothing to show
    // but the t = 0 frame: the status messages say which phase the run is in. Watched from the queue, so that the
    // stream sees the run start: C4 on paper-x2, whose set-up and first step take about a second each, behind a
    // run that holds the one slot until it is stopped.
    let (addr, manager) = server_with("phase", 1).await;
    let holder = submit(&manager, r#"{"end_time_s": 1.0}"#);
    let id = submit(&manager, r#"{"end_time_s": 0.01, "resolution": "paper-x2"}"#);
    let mut ws = connect(addr, &id).await;
    let _ = mesh(&mut ws).await;
    manager.stop(&holder).unwrap();
    let mut seen: Vec<String> = Vec::new(); // each status message's phase ("-" for none), and "frame N" per frame
    loop {
        match next(&mut ws).await {
            Msg::Frame(f) => seen.push(format!("frame {}", f.header.step)),
            Msg::Status(s) => {
                seen.push(s["phase"].as_str().unwrap_or("-").to_string());
                if is_final(s["status"].as_str().unwrap()) {
                    assert_eq!(s["status"], "completed", "{s}");
                    break;
                }
            }
            Msg::Mesh(_) => panic!("a second mesh message"),
        }
    }
    println!("status phases and frames of the queued run: {seen:?}");
    let first_step = capflow_server::runs::FIRST_STEP;
    let at = |what: &str| seen.iter().position(|s| s == what);
    let phase = at(first_step).unwrap_or_else(|| panic!("no '{first_step}' in {seen:?}"));
    let stepped = seen.iter().position(|s| s.starts_with("frame ") && s != "frame 0").expect("a frame after a step");
    assert!(phase < stepped, "{seen:?}");
    assert_eq!(seen.last().map(String::as_str), Some("-"), "the final status has no phase: {seen:?}");
    if let Some(setting_up) = at(capflow_server::runs::SETTING_UP) {
        assert!(setting_up < phase, "{seen:?}");
    }
}
