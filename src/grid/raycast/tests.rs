//! Ray casting against scenes whose free and occupied cells are known, and the four-lane
//! paths bit for bit against the one-at-a-time ones.

use super::*;

fn flat_ground_scan(sensor: &Point3<f64>, radii: &[f64], extra: &[Point]) -> Vec<Point> {
    let mut points = Vec::new();
    for k in 0..720 {
        let a = k as f64 * std::f64::consts::TAU / 720.0;
        for &r in radii {
            points.push([
                (sensor.x + r * a.cos()) as f32,
                (sensor.y + r * a.sin()) as f32,
                0.0,
                0.3,
            ]);
        }
    }
    points.extend_from_slice(extra);
    points
}

#[test]
fn a_ray_clears_each_cell_it_crosses_in_the_band_once_and_not_its_end() {
    let window = GridWindow::spanning((0, 0), (9, 9), 1.0);
    let ground = vec![0.0f32; window.len()];
    let mut marks = vec![0u8; window.len()];
    // From (0.5, 0.5) at 0.5 m to (3.5, 1.5) at 0.5 m: crosses (0,0) (1,0) (2,1) or (1,1)...
    let ray = Segment {
        su: 0.5,
        sv: 0.5,
        eu: 3.5,
        ev: 1.5,
        z0: 0.5,
        dz_lo: 0.0,
        dz_hi: 0.0,
    };
    clear_along(&ray, 0.0, 1.0, &(0.3, 1.0), &ground, &window, &mut marks);
    let cleared: Vec<_> = (0..window.len())
        .filter(|&k| marks[k] == MISS)
        .map(|k| window.cell(k))
        .collect();
    assert_eq!(cleared.len(), 4, "{cleared:?}");
    assert!(cleared.contains(&(0, 0)) && !cleared.contains(&(3, 1)));
    // The same ray 2 m up clears nothing.
    let mut marks = vec![0u8; window.len()];
    clear_along(
        &Segment { z0: 2.0, ..ray },
        0.0,
        1.0,
        &(0.3, 1.0),
        &ground,
        &window,
        &mut marks,
    );
    assert!(!marks.contains(&MISS));
}

#[test]
fn one_walk_for_a_run_of_end_heights_clears_what_the_rays_clear_one_by_one() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let window = GridWindow::spanning((0, 0), (99, 99), 0.2);
    // Uneven ground, up to ±0.6 m.
    let ground: Vec<f32> = (0..window.len())
        .map(|_| rng.random_range(-0.6..0.6))
        .collect();
    let band = (0.3f32, 1.0f32);
    let anywhere = (-0.6 + band.0, 0.6 + band.1);
    let (su, sv, sz) = (50.3, 49.6, 1.73f32);
    let mut compared = 0;
    for _ in 0..400 {
        let (eu, ev) = (
            rng.random_range(0..100) as f64 + 0.5,
            rng.random_range(0..100) as f64 + 0.5,
        );
        // A run of end heights, no gap wider than the band.
        let mut heights = vec![rng.random_range(-1.0f32..3.0)];
        for _ in 0..rng.random_range(0..6) {
            let last = *heights.last().unwrap();
            heights.push(last + rng.random_range(0.0..band.1 - band.0));
        }
        let ray = |lo: f32, hi: f32| Segment::new((su, sv, sz), (eu, ev), lo, hi);
        let mut one_by_one = vec![0u8; window.len()];
        for &z in &heights {
            if let Some((t0, t1)) = band_stretch(sz, z, anywhere.0, anywhere.1) {
                let (t0, t1) = (t0 as f64, t1 as f64);
                clear_along(&ray(z, z), t0, t1, &band, &ground, &window, &mut one_by_one);
            }
        }
        let mut together = vec![0u8; window.len()];
        let (lo, hi) = (heights[0], *heights.last().unwrap());
        if let Some((t0, t1)) = walk_stretch(sz, lo, hi, anywhere) {
            let (t0, t1) = (t0 as f64, t1 as f64);
            clear_along(&ray(lo, hi), t0, t1, &band, &ground, &window, &mut together);
        }
        let differ = (0..window.len())
            .filter(|&k| one_by_one[k] != together[k])
            .count();
        assert_eq!(differ, 0, "heights {heights:?} to ({eu}, {ev})");
        compared += one_by_one.iter().filter(|&&m| m == MISS).count();
    }
    assert!(compared > 1000, "the rays cleared cells: {compared}");
}

#[test]
fn end_cells_list_each_cells_distinct_heights_in_order_near_and_far_from_the_sensor() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut ends = EndCells::default();
    for round in 0..3 {
        // Heights around step 7 (the sensor's), most within the word's steps.
        ends.reset(50, 7);
        let mut truth = std::collections::BTreeMap::<usize, (Vec<i64>, u8)>::new();
        for _ in 0..400 {
            let cell = rng.random_range(0..50);
            let zq = rng.random_range(-60..80) + round;
            let end = [End::Nothing, End::Ground, End::Obstacle][rng.random_range(0..3)];
            ends.add(cell, zq, end);
            let entry = truth.entry(cell).or_default();
            entry.0.push(zq);
            entry.1 |= 1 << end as u8;
        }
        let mut seen = Vec::new();
        ends.for_each_cell(|cell, heights, kinds| {
            seen.push((cell, (heights.collect::<Vec<_>>(), kinds)));
        });
        let truth: Vec<_> = truth
            .into_iter()
            .map(|(cell, (mut zs, kinds))| {
                zs.sort_unstable();
                zs.dedup();
                (cell, (zs, kinds))
            })
            .collect();
        assert!(truth.iter().any(|(_, (zs, _))| zs[0] < 7 - STEPS / 2));
        assert!(
            truth
                .iter()
                .any(|(_, (zs, _))| *zs.last().unwrap() >= 7 - STEPS / 2 + STEPS)
        );
        assert_eq!(seen, truth, "round {round}");
    }
    // A scan whose cells were never listed leaves nothing behind for the next.
    ends.add(3, 7, End::Ground);
    ends.reset(50, 7);
    let mut left = 0;
    ends.for_each_cell(|_, _, _| left += 1);
    assert_eq!(left, 0);
}

#[test]
fn walks_trimmed_to_their_wedges_ground_clear_what_walks_over_the_whole_window_clear() {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    // Window cells of 0.2 m (5 to a ground cell) and of 0.3 m (straddling ground cells).
    for resolution in [0.2, 0.3] {
        let window = GridWindow::spanning((-150, -140), (149, 139), resolution);
        let origin = cell_of(-150.0 * resolution, -140.0 * resolution, 1.0);
        let (width, height) = (
            (300.0 * resolution).ceil() as usize + 2,
            (280.0 * resolution).ceil() as usize + 2,
        );
        // Flat ground with a few raised blocks, as buildings make it, and holes (the
        // fallback).
        let z = (0..width * height)
            .map(|_| match rng.random_range(0..40) {
                0 => f32::NAN,
                1..=3 => rng.random_range(1.0..4.0),
                _ => rng.random_range(-0.1..0.1),
            })
            .collect();
        let ground = Ground {
            resolution: 1.0,
            origin,
            width,
            height,
            z,
            fallback: 0.05,
        };
        let cells = ground.on_window(&window);
        let (g_lo, g_hi) = cells
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |a, &g| {
                (a.0.min(g), a.1.max(g))
            });
        let band = (0.3f32, 1.0f32);
        let (su, sv, sz) = (151.3, 137.9, 1.73f32);
        let sectors = SectorGround::new(&ground, &window, su, sv);
        let (mut whole, mut trimmed) = (vec![0u8; window.len()], vec![0u8; window.len()]);
        for _ in 0..3000 {
            let (eu, ev) = (
                rng.random_range(0..300) as f64 + 0.5,
                rng.random_range(0..280) as f64 + 0.5,
            );
            let z_lo = rng.random_range(-0.5f32..3.0);
            let z_hi = z_lo + rng.random_range(0.0..0.7);
            let ray = Segment::new((su, sv, sz), (eu, ev), z_lo, z_hi);
            let k = sector_of(eu - su, ev - sv);
            let bands = [
                ((g_lo + band.0, g_hi + band.1), &mut whole),
                (
                    (sectors.lo[k] + band.0, sectors.hi[k] + band.1),
                    &mut trimmed,
                ),
            ];
            for (anywhere, marks) in bands {
                if let Some((t0, t1)) = walk_stretch(sz, z_lo, z_hi, anywhere) {
                    let (t0, t1) = (t0 as f64, t1 as f64);
                    clear_along(&ray, t0, t1, &band, &cells, &window, marks);
                }
            }
        }
        let cleared = whole.iter().filter(|&&m| m == MISS).count();
        let differ = (0..window.len())
            .filter(|&k| whole[k] != trimmed[k])
            .count();
        assert!(cleared > 5000, "{cleared}");
        // Only where a walk's first cell is found by rounding a point on a cell's edge.
        assert!(
            differ * 10_000 <= cleared,
            "{differ} of {cleared} at {resolution} m"
        );
    }
}

#[test]
fn ground_returns_clear_the_space_around_the_sensor() {
    let sensor = Point3::new(0.0, 0.0, 1.73);
    let window = GridWindow::centred_on(&sensor, 50.0, 0.2);
    let evidence = scan_evidence(
        &flat_ground_scan(&sensor, &[3.0, 6.0, 10.0, 15.0, 20.0], &[]),
        &sensor,
        &window,
        &RaycastParams::default(),
    );
    let at = |x: f64, y: f64| evidence.marks[window.index(cell_of(x, y, 0.2)).unwrap()];
    assert_eq!(at(5.0, 0.1), MISS);
    assert_eq!(at(-8.0, 0.05), MISS);
    assert_eq!(at(24.0, 0.0), 0, "nothing seen past the last ring");
    assert!(!evidence.marks.contains(&HIT));
}

#[test]
fn a_pole_is_a_hit_and_a_beam_flying_over_a_car_does_not_clear_it() {
    let sensor = Point3::new(0.0, 0.0, 1.73);
    let window = GridWindow::centred_on(&sensor, 60.0, 0.2);
    // Ground seen out to 6 m; a pole at (8, 0) with returns 0.5..2 m up; a wall at (20, 8.4)
    // hit 6 m up by a ray that passes (12, 5) 4.4 m up, where a car could stand unseen.
    let mut extra: Vec<Point> = (0..6)
        .map(|k| [8.0, 0.05, 0.5 + 0.3 * k as f32, 0.5])
        .collect();
    extra.push([20.1, 8.4, 6.0, 0.5]);
    let evidence = scan_evidence(
        &flat_ground_scan(&sensor, &[3.0, 6.0], &extra),
        &sensor,
        &window,
        &RaycastParams::default(),
    );
    let at = |x: f64, y: f64| evidence.marks[window.index(cell_of(x, y, 0.2)).unwrap()];
    assert_eq!(at(8.0, 0.05), HIT);
    assert_eq!(
        at(12.0, 5.0),
        0,
        "a ray high above a cell does not clear it"
    );
    assert_eq!(
        at(4.5, 0.1),
        MISS,
        "ground seen beyond is cleared on the way"
    );
    assert_eq!(at(20.1, 8.4), 0, "an overhang is not a hit");
}
