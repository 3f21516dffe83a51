//! The routes a synthetic drive takes, as a centre line parametrised by the distance driven:
//! the curving street, laps of a city block, and a straight street whose blocks repeat.

use crate::math::{Isometry, Translation3, UnitQuaternion, Vector3};

/// Which route a drive takes.
#[derive(Debug, Clone, Copy, PartialEq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Route {
    /// A gently curving street that never comes back.
    #[default]
    Street,
    /// Laps of a rounded rectangular block ([`BLOCK_LENGTH`] by [`BLOCK_WIDTH`] between the
    /// straight roads' centre lines, corners of radius [`CORNER_RADIUS`]), driven
    /// anticlockwise: every lap after the first revisits the first.
    Loop,
    /// A straight street whose blocks repeat exactly every [`ALIAS_PERIOD`] metres: places
    /// look alike that are not the same.
    Aliased,
}

/// The loop's straight sides along x, between the corners, in metres.
pub const BLOCK_LENGTH: f64 = 130.0;
/// The loop's straight sides along y, between the corners, in metres.
pub const BLOCK_WIDTH: f64 = 50.0;
/// The radius of the loop's corners, in metres.
pub const CORNER_RADIUS: f64 = 20.0;
/// How often the aliased street repeats, in metres.
pub const ALIAS_PERIOD: f64 = 60.0;

/// A point of the centre line: where it is and which way it heads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnRoute {
    /// World x, metres.
    pub x: f64,
    /// World y, metres.
    pub y: f64,
    /// Heading from the x axis, radians.
    pub heading: f64,
    /// Curvature, 1/m, positive to the left.
    pub curvature: f64,
}

impl Route {
    /// The length of one lap of the loop; `None` for the routes that do not close.
    pub fn lap_length(self) -> Option<f64> {
        (self == Route::Loop)
            .then(|| 2.0 * BLOCK_LENGTH + 2.0 * BLOCK_WIDTH + std::f64::consts::TAU * CORNER_RADIUS)
    }

    /// The centre line `s` metres from the start.
    pub fn at(self, s: f64) -> OnRoute {
        match self {
            Route::Street => {
                let (y, heading) = wavy(s);
                OnRoute {
                    x: s,
                    y,
                    heading,
                    curvature: 0.0,
                }
            }
            Route::Aliased => OnRoute {
                x: s,
                y: 0.0,
                heading: 0.0,
                curvature: 0.0,
            },
            Route::Loop => block(s.rem_euclid(self.lap_length().expect("a loop has a lap"))),
        }
    }

    /// The LiDAR's true pose `s` metres from the start, `height` above the ground: level, on
    /// the centre line, facing along it.
    pub fn pose_at(self, s: f64, height: f64) -> Isometry {
        let c = self.at(s);
        Isometry::from_parts(
            Translation3::new(c.x, c.y, height),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), c.heading),
        )
    }

    /// The ground point `lateral` metres to the left of the centre line at `s`, and the
    /// heading there.
    pub fn beside(self, s: f64, lateral: f64) -> ([f64; 2], f64) {
        let c = self.at(s);
        let (sin, cos) = c.heading.sin_cos();
        ([c.x - lateral * sin, c.y + lateral * cos], c.heading)
    }
}

/// The street's centre line: lateral offset `y` at distance `x`, and its heading.
fn wavy(x: f64) -> (f64, f64) {
    const AMPLITUDE: f64 = 4.0;
    const WAVELENGTH: f64 = 240.0;
    let k = std::f64::consts::TAU / WAVELENGTH;
    let y = AMPLITUDE * (k * x).sin();
    let slope = AMPLITUDE * k * (k * x).cos();
    (y, slope.atan())
}

/// The block's centre line `s` metres into a lap (0 ≤ s < lap): from the middle of the south
/// side, east, then anticlockwise round the block.
fn block(s: f64) -> OnRoute {
    let (a, b, r) = (BLOCK_LENGTH, BLOCK_WIDTH, CORNER_RADIUS);
    let arc = std::f64::consts::FRAC_PI_2 * r;
    // The sides in order, each a straight then a corner: (length, start point, heading).
    let half = a / 2.0;
    let legs = [
        (half, [0.0, 0.0], 0.0),
        (b, [half + r, r], std::f64::consts::FRAC_PI_2),
        (a, [half, b + 2.0 * r], std::f64::consts::PI),
        (b, [-half - r, b + r], -std::f64::consts::FRAC_PI_2),
        (half, [-half, 0.0], 0.0),
    ];
    let mut left = s;
    for (i, (length, start, heading)) in legs.iter().enumerate() {
        if left < *length || i == legs.len() - 1 {
            let (sin, cos) = f64::sin_cos(*heading);
            return OnRoute {
                x: start[0] + left * cos,
                y: start[1] + left * sin,
                heading: *heading,
                curvature: 0.0,
            };
        }
        left -= length;
        if i < 4 {
            if left < arc {
                // A left turn about the corner's centre, r to the left of the leg's end.
                let (sin, cos) = heading.sin_cos();
                let end = [start[0] + length * cos, start[1] + length * sin];
                let centre = [end[0] - r * sin, end[1] + r * cos];
                let turned = heading + left / r;
                return OnRoute {
                    x: centre[0] + r * turned.sin(),
                    y: centre[1] - r * turned.cos(),
                    heading: turned,
                    curvature: 1.0 / r,
                };
            }
            left -= arc;
        }
    }
    unreachable!("the last leg takes the rest")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loop_is_closed_and_continuous() {
        let lap = Route::Loop.lap_length().unwrap();
        assert!((lap - 485.66).abs() < 0.01, "{lap}");
        let start = Route::Loop.at(0.0);
        let end = Route::Loop.at(lap - 1e-9);
        assert!((start.x - end.x).abs() < 1e-6 && (start.y - end.y).abs() < 1e-6);
        let step = 0.05;
        let mut s = 0.0;
        while s < lap {
            let (p, q) = (Route::Loop.at(s), Route::Loop.at(s + step));
            let d = (q.x - p.x).hypot(q.y - p.y);
            assert!((d - step).abs() < 1e-3, "jump of {d} m at {s}");
            let turn = (q.heading - p.heading).rem_euclid(std::f64::consts::TAU);
            assert!(turn < 0.01, "heading jumps by {turn} at {s}");
            s += step;
        }
    }

    #[test]
    fn a_second_lap_drives_over_the_first() {
        let lap = Route::Loop.lap_length().unwrap();
        for s in [3.0, 100.0, 250.0, 400.0] {
            let (a, b) = (
                Route::Loop.pose_at(s, 1.7),
                Route::Loop.pose_at(s + lap, 1.7),
            );
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-9);
        }
    }

    #[test]
    fn the_street_is_the_wavy_one() {
        let c = Route::Street.at(60.0);
        assert!((c.y - 4.0).abs() < 1e-9 && c.x == 60.0);
    }
}
