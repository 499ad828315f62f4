//! Helpers shared by the hand-written (non-criterion) benchmarks.

/// The benchmark's arguments `NUMBER… [-- SCENE…]` (cargo's own `--bench` flag is skipped):
/// the numbers that parse as `T`, and the scene paths after `--`.
pub fn numbers_and_scenes<T: std::str::FromStr>() -> (Vec<T>, Vec<String>) {
    let args = bench_args();
    let (numbers, scenes) = match args.iter().position(|a| a == "--") {
        Some(i) => (&args[..i], &args[i + 1..]),
        None => (&args[..], &[][..]),
    };
    let numbers = numbers.iter().filter_map(|a| a.parse().ok()).collect();
    (numbers, scenes.to_vec())
}

/// The benchmark's own arguments, without cargo's `--bench` flag.
pub fn bench_args() -> Vec<String> {
    std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect()
}
