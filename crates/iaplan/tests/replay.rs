//! The browser replay: the embedded data reads back, the page is self-contained and small
//! enough, and (with `IAPLAN_CHROMIUM` pointing to a Chromium binary) the page runs in
//! headless Chromium without a console error, animates, and draws a picture that is not blank.
//!
//! The pages are left in Cargo's test temporary directory (`target/tmp/replay/`) to be looked
//! at: `s1.html`, `s1.png` (the headless screenshot), `e2-110s.html`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use iaplan::replay::{replay_data, replay_html, write_replay_html, ReplayData};
use iaplan::sim::run::{run, RunOptions, RunResult};
use iaplan::sim::scenario::Scenario;
use iaplan::vehicle::VehicleParams;

fn out_dir() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("replay");
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run_with_plans(s: &Scenario) -> RunResult {
    let opts = RunOptions {
        keep_plans: true,
        ..Default::default()
    };
    run(s, &opts, &mut |_| {}).unwrap()
}

fn s1(duration_s: f64) -> (Scenario, ReplayData) {
    let mut s = Scenario::s1();
    s.duration_s = duration_s;
    let r = run_with_plans(&s);
    let d = replay_data(&s, &r, &VehicleParams::default());
    (s, d)
}

/// The JSON text of the page's data block.
fn embedded_json(html: &str) -> &str {
    let open = r#"<script type="application/json" id="replay-data">"#;
    let start = html.find(open).expect("the data block") + open.len();
    let len = html[start..]
        .find("</script>")
        .expect("the end of the data block");
    &html[start..start + len]
}

fn check_self_contained(html: &str) {
    for bad in [
        "http://", "https://", "//cdn", "@import", "<link", "src=\"", "url(",
    ] {
        assert!(!html.contains(bad), "the page refers to {bad:?}");
    }
}

#[test]
fn the_page_embeds_the_run_and_needs_nothing_else() {
    let (s, data) = s1(5.0);
    // 0 to 5 s at 0.1 s steps.
    assert_eq!(data.frames.len(), 51);
    assert_eq!(data.ego.speed.len(), 51);
    assert_eq!(data.frames[0].cars.len(), 1 + s.vehicles.len());
    assert_eq!(data.frames[0].cars[0].0, 0, "the ego first");
    // Plans at 0, 0.5, ..., 4.5 s (and any fallback in between).
    assert!(data.plans.len() >= 10, "{} plans", data.plans.len());
    assert!(data.plans.windows(2).all(|w| w[0].t < w[1].t));
    let p = &data.plans[0];
    assert_eq!(p.path.len(), 21);
    assert!(!p.obstacles.is_empty());
    for o in &p.obstacles {
        assert_eq!(o.poses.len(), 21);
        // Semi-axes ordered and finite; the ellipses grow with the horizon.
        assert!(o
            .poses
            .iter()
            .all(|q| q[3] >= q[4] && q[4] >= 0.0 && q[3].is_finite()));
        assert!(o.poses[20][3] >= o.poses[1][3]);
    }

    let path = out_dir().join("s1-5s.html");
    write_replay_html(&path, &data, "S1 replay").unwrap();
    let html = std::fs::read_to_string(&path).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.contains("<title>S1 replay</title>"));
    check_self_contained(&html);
    let v: serde_json::Value = serde_json::from_str(embedded_json(&html)).unwrap();
    assert_eq!(v["format"], "iaplan-replay/1");
    assert_eq!(v["frames"].as_array().unwrap().len(), 51);
    assert_eq!(v["ego"]["status"].as_array().unwrap().len(), 51);
    assert_eq!(v["plans"].as_array().unwrap().len(), data.plans.len());
    assert_eq!(v["road"]["lanes"].as_array().unwrap().len(), 2);
    assert_eq!(v["frames"][10]["t"], 1.0);
    let car = &v["frames"][0]["cars"][0];
    assert_eq!(car.as_array().unwrap().len(), 5);
    assert_eq!(car[0], 0);
    assert!(html.len() < 400_000, "{} bytes for 5 s", html.len());
    // Without a trace the frames hold the ego alone.
    let mut r = run_with_plans(&s);
    r.trace = None;
    let d = replay_data(&s, &r, &VehicleParams::default());
    assert_eq!(d.frames.len(), 51);
    assert!(d
        .frames
        .iter()
        .all(|f| f.cars.len() == 1 && f.cars[0].0 == 0));
}

#[test]
fn file_sizes_of_a_20_s_s1_and_a_110_s_e2_run() {
    let (_, d) = s1(20.0);
    let html = replay_html(&d, "S1, 20 s");
    check_self_contained(&html);
    let (s1_bytes, s1_plans) = (html.len(), d.plans.len());
    std::fs::write(out_dir().join("s1-20s.html"), &html).unwrap();

    let mut e2 = Scenario::e2(0);
    e2.duration_s = 110.0;
    let r = run_with_plans(&e2);
    let d = replay_data(&e2, &r, &VehicleParams::default());
    assert_eq!(d.frames.len(), 1101);
    let html = replay_html(&d, "E2 seed 0, 110 s");
    check_self_contained(&html);
    let v: serde_json::Value = serde_json::from_str(embedded_json(&html)).unwrap();
    assert_eq!(v["frames"].as_array().unwrap().len(), 1101);
    std::fs::write(out_dir().join("e2-110s.html"), &html).unwrap();
    eprintln!(
        "replay sizes: S1 20 s {:.0} kB ({s1_plans} plans), E2 110 s {:.2} MB ({} plans, {} vehicles)",
        s1_bytes as f64 / 1e3,
        html.len() as f64 / 1e6,
        d.plans.len(),
        d.vehicles.len(),
    );
    assert!(s1_bytes < 1_000_000, "S1 20 s: {s1_bytes} bytes");
    assert!(html.len() < 5_000_000, "E2 110 s: {} bytes", html.len());
}

// ---- headless Chromium ----

/// Runs Chromium with a fresh profile; returns (stdout, stderr). Killed after two minutes.
fn chromium(bin: &str, dir: &Path, name: &str, args: &[String]) -> (String, String) {
    let profile = dir.join(format!("profile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&profile);
    std::fs::create_dir_all(&profile).unwrap();
    let (out_path, err_path) = (
        dir.join(format!("{name}.out")),
        dir.join(format!("{name}.err")),
    );
    let mut child = Command::new(bin)
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-extensions",
            "--mute-audio",
            "--hide-scrollbars",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .unwrap_or_else(|e| panic!("starting {bin}: {e}"));
    let started = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if started.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium ({name}) did not finish within 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let _ = std::fs::remove_dir_all(&profile);
    let out = std::fs::read_to_string(&out_path).unwrap_or_default();
    let err = std::fs::read_to_string(&err_path).unwrap_or_default();
    assert!(
        status.success(),
        "chromium ({name}) exited with {status}:\n{err}"
    );
    (out, err)
}

/// The lines of Chromium's log that report something the page itself raised: console
/// messages (`CONSOLE` lines, which Chromium writes for every `console.*` call and uncaught
/// exception of a page; this page writes none when all is well) and uncaught exceptions.
/// Chromium's own noise (D-Bus, GPU, fonts, updater, network-service warnings) names neither
/// and is ignored.
fn page_errors(stderr: &str, page_url: &str) -> Vec<String> {
    stderr
        .lines()
        .filter(|l| {
            l.contains("CONSOLE")
                || l.contains("Uncaught")
                || (l.contains(page_url) && (l.contains("Error") || l.contains("error")))
        })
        .map(str::to_string)
        .collect()
}

/// The page's `<pre id="state">` JSON from a dumped DOM.
fn page_state(dom: &str) -> serde_json::Value {
    let open = dom
        .find("<pre id=\"state\"")
        .expect("the state element in the DOM");
    let body = &dom[open..];
    let (a, b) = (body.find('>').unwrap() + 1, body.find("</pre>").unwrap());
    serde_json::from_str(&unescape_html(&body[a..b]))
        .unwrap_or_else(|e| panic!("state {:?}: {e}", &body[a..b]))
}

fn unescape_html(s: &str) -> String {
    s.replace("&quot;", "\"")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

#[test]
#[ignore = "needs IAPLAN_CHROMIUM=/path/to/chromium (see .ci/chromium-test.sh)"]
fn the_page_runs_in_headless_chromium_without_errors() {
    let Some(bin) = std::env::var_os("IAPLAN_CHROMIUM") else {
        // Rust's harness has no "skipped" outcome; say so where it cannot be missed: straight
        // to the process's stderr, past the harness's output capture.
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED the_page_runs_in_headless_chromium_without_errors: IAPLAN_CHROMIUM is not set \
             (run `sh .ci/chromium-test.sh`, which installs Chromium and sets it); \
             the page was NOT tested in a browser"
        );
        return;
    };
    let bin = bin.into_string().expect("a UTF-8 path");
    assert!(
        Path::new(&bin).is_file(),
        "IAPLAN_CHROMIUM={bin} is not a file"
    );
    let dir = out_dir();
    let (_, data) = s1(20.0);
    let page = dir.join("s1.html");
    write_replay_html(&page, &data, "S1 closed loop").unwrap();
    let base = format!("file://{}", page.canonicalize().unwrap().display());
    // Two playback seconds per virtual second: about 10 s into the run after 5 s.
    let url = format!("{base}?autoplay=1&rate=2");

    // The DOM after five seconds of (virtual) playback; the page's self-test presses the
    // space bar twice and resizes the top view on the way.
    let (dom, err) = chromium(
        &bin,
        &dir,
        "dom",
        &[
            "--virtual-time-budget=5000".into(),
            "--window-size=1280,800".into(),
            "--dump-dom".into(),
            format!("{url}&selftest=1"),
        ],
    );
    let errors = page_errors(&err, &base);
    assert!(
        errors.is_empty(),
        "the page reported errors:\n{}",
        errors.join("\n")
    );
    let state = page_state(&dom);
    eprintln!("page state after 5 s: {state}");
    assert_eq!(
        state["errors"], 0,
        "console errors: {}",
        state["error_messages"]
    );
    assert_eq!(state["frames"], data.frames.len());
    let frame = state["frame"].as_u64().unwrap();
    assert!(frame > 0, "the animation did not advance: {state}");
    assert!(state["frames_drawn"].as_u64().unwrap() > 10, "{state}");
    assert_eq!(state["selftest"], "ok", "{state}");

    // A small window (another layout), paused at 15 s: drawn once, without errors.
    let (dom, err) = chromium(
        &bin,
        &dir,
        "small",
        &[
            "--virtual-time-budget=2000".into(),
            "--window-size=640,480".into(),
            "--dump-dom".into(),
            format!("{base}?autoplay=0&t=15&window=80&lateral=1"),
        ],
    );
    let errors = page_errors(&err, &base);
    assert!(
        errors.is_empty(),
        "the page reported errors:\n{}",
        errors.join("\n")
    );
    let small = page_state(&dom);
    assert_eq!(
        small["errors"], 0,
        "console errors: {}",
        small["error_messages"]
    );
    assert_eq!(small["frame"], 150, "{small}");
    assert_eq!(small["playing"], false, "{small}");
    assert_eq!(small["window_m"], 80, "{small}");

    // The checks see errors: the same page with a script that fails after 0.1 s.
    let html = std::fs::read_to_string(&page).unwrap();
    let broken = dir.join("broken.html");
    std::fs::write(
        &broken,
        html.replace(
            "</body>",
            "<script>setTimeout(function () { console.error(\"seen\"); notDefined(); }, 100);</script></body>",
        ),
    )
    .unwrap();
    let broken_url = format!("file://{}", broken.canonicalize().unwrap().display());
    let (dom, err) = chromium(
        &bin,
        &dir,
        "broken",
        &[
            "--virtual-time-budget=1000".into(),
            "--dump-dom".into(),
            broken_url.clone(),
        ],
    );
    assert_eq!(page_state(&dom)["errors"], 2, "the page's own counter");
    let seen = page_errors(&err, &broken_url);
    assert!(
        seen.iter().any(|l| l.contains("seen")) && seen.iter().any(|l| l.contains("notDefined")),
        "the log filter missed the errors: {seen:?}\n{err}"
    );

    // A screenshot: the picture is not blank, and the ego is drawn where the view puts it.
    let png_path = dir.join("s1.png");
    let _ = std::fs::remove_file(&png_path);
    let (_, err) = chromium(
        &bin,
        &dir,
        "shot",
        &[
            "--virtual-time-budget=5000".into(),
            "--window-size=1280,800".into(),
            format!("--screenshot={}", png_path.display()),
            url,
        ],
    );
    let errors = page_errors(&err, &base);
    assert!(
        errors.is_empty(),
        "the page reported errors:\n{}",
        errors.join("\n")
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&png_path).expect("the screenshot"),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let (w, h) = (info.width as usize, info.height as usize);
    assert_eq!((w, h), (1280, 800));
    let channels = info.color_type.samples();
    assert!(channels >= 3, "{:?}", info.color_type);
    let px = |x: usize, y: usize| {
        let i = (y * w + x) * channels;
        [buf[i], buf[i + 1], buf[i + 2]]
    };
    let mut colours = std::collections::HashSet::new();
    let mut ego_px = 0;
    for y in 0..h {
        for x in 0..w {
            let c = px(x, y);
            colours.insert(c);
            // The ego's fill (#ff9f1c) in the top view around 40 % of the width.
            if (w * 3 / 10..w / 2).contains(&x)
                && (60..h / 2).contains(&y)
                && c == [0xff, 0x9f, 0x1c]
            {
                ego_px += 1;
            }
        }
    }
    eprintln!(
        "screenshot {w}x{h}: {} colours, {ego_px} ego pixels",
        colours.len()
    );
    assert!(
        colours.len() > 200,
        "a blank picture: {} colours",
        colours.len()
    );
    assert!(ego_px > 40, "the ego is not drawn: {ego_px} pixels");
}
