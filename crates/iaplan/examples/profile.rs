//! Prints the planner's stage times per obstacle count (`iaplan::bench::profile`).
//!
//! `cargo run --release --example profile -- 0,10,20,30`

fn main() {
    let obstacles: Vec<usize> = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "0,10,20,30".into())
        .split(',')
        .map(|s| s.trim().parse().expect("obstacle counts, comma separated"))
        .collect();
    let cfg = iaplan::bench::BenchConfig {
        obstacles,
        ..Default::default()
    };
    let rows = iaplan::bench::profile(&cfg, &mut |_, _| {});
    print!("{}", iaplan::bench::format_profile(&rows));
}
