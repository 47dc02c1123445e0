//! Unit tests of `quadsim batch`: the shards, the statistics, the bootstrap.

use super::statistics::{bootstrap_mean, Stats};
use super::*;
use quad_model::rng::Rng;

#[test]
fn shards_cover_every_flight_once() {
    for flights in [1usize, 7, 100, 1001] {
        for count in 1..=8usize {
            let mut next = 0;
            for index in 0..count {
                let r = Shard { index, count }.range(flights);
                assert_eq!(r.start, next);
                next = r.end;
            }
            assert_eq!(next, flights);
        }
    }
    assert!(parse_shard("3/3").is_err());
    assert!(parse_shard("0/0").is_err());
    assert_eq!(parse_shard("2/5"), Ok(Shard { index: 2, count: 5 }));
}

#[test]
fn statistics_are_those_of_the_values() {
    let s = Stats::of(&[1.0, 2.0, 3.0, 4.0]).expect("values");
    assert_eq!(s.mean, 2.5);
    assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
    assert_eq!(s.p50, 2.5);
    assert!((s.p5 - 1.15).abs() < 1e-12);
    assert!(Stats::of(&[]).is_none());
}

#[test]
fn the_bootstrap_interval_holds_the_mean_and_narrows_with_more_draws() {
    let mut rng = Rng::from_seed(1);
    let noisy = |n: usize, rng: &mut Rng| -> Vec<f64> { (0..n).map(|_| 1.0 + rng.standard_normal()).collect() };
    let small = noisy(20, &mut rng);
    let large = noisy(2000, &mut rng);
    let (m_small, ci_small) = bootstrap_mean(&small, &mut rng).expect("values");
    let (m_large, ci_large) = bootstrap_mean(&large, &mut rng).expect("values");
    assert!(ci_small[0] < m_small && m_small < ci_small[1]);
    assert!(ci_large[0] < 1.0 && 1.0 < ci_large[1], "{ci_large:?}");
    assert!((ci_large[1] - ci_large[0]) < 0.25 * (ci_small[1] - ci_small[0]));
    assert!((m_large - 1.0).abs() < 0.1);
    // The same stream gives the same interval.
    let again = bootstrap_mean(&small, &mut Rng::from_seed(5));
    assert_eq!(again, bootstrap_mean(&small, &mut Rng::from_seed(5)));
}
