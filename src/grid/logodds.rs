//! Log-odds occupancy, with OctoMap's defaults.

/// Sensor model and clamping, as probabilities. Defaults are OctoMap's.
#[derive(Debug, Clone, Copy)]
pub struct LogOddsParams {
    /// Probability a hit sets. Default 0.7.
    pub hit: f64,
    /// Probability a miss sets. Default 0.4.
    pub miss: f64,
    /// Lowest probability a cell can reach. Default 0.12.
    pub clamp_min: f64,
    /// Highest probability a cell can reach. Default 0.97.
    pub clamp_max: f64,
}

impl Default for LogOddsParams {
    fn default() -> Self {
        LogOddsParams {
            hit: 0.7,
            miss: 0.4,
            clamp_min: 0.12,
            clamp_max: 0.97,
        }
    }
}

/// `ln(p / (1 − p))`.
///
/// ```
/// assert!((scanmap::grid::logodds::logit(0.7) - 0.8473).abs() < 1e-4);
/// ```
pub fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// The probability of log-odds `l`.
pub fn probability(l: f64) -> f64 {
    1.0 / (1.0 + (-l).exp())
}

/// The log-odds increments and bounds of `params`, in f32 for the map.
#[derive(Debug, Clone, Copy)]
pub struct LogOdds {
    /// Added for a hit.
    pub hit: f32,
    /// Added for a miss (negative).
    pub miss: f32,
    /// Lower clamp.
    pub min: f32,
    /// Upper clamp.
    pub max: f32,
}

impl From<LogOddsParams> for LogOdds {
    fn from(p: LogOddsParams) -> Self {
        LogOdds {
            hit: logit(p.hit) as f32,
            miss: logit(p.miss) as f32,
            min: logit(p.clamp_min) as f32,
            max: logit(p.clamp_max) as f32,
        }
    }
}

impl LogOdds {
    /// `l` after `hits` hits and `misses` misses, clamped.
    pub fn accumulate(&self, l: f32, hits: u32, misses: u32) -> f32 {
        (l + hits as f32 * self.hit + misses as f32 * self.miss).clamp(self.min, self.max)
    }

    /// The `OccupancyGrid` value of log-odds `l`: the probability in percent, 0..=100.
    pub fn to_cell(l: f32) -> i8 {
        (probability(l as f64) * 100.0).round() as i8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn octomap_defaults_clamp_at_12_and_97_percent() {
        let lo = LogOdds::from(LogOddsParams::default());
        let mut l = 0.0;
        for _ in 0..100 {
            l = lo.accumulate(l, 1, 0);
        }
        assert_eq!(LogOdds::to_cell(l), 97);
        for _ in 0..100 {
            l = lo.accumulate(l, 0, 1);
        }
        assert_eq!(LogOdds::to_cell(l), 12);
        assert_eq!(LogOdds::to_cell(lo.accumulate(0.0, 1, 0)), 70);
        assert_eq!(LogOdds::to_cell(lo.accumulate(0.0, 0, 1)), 40);
    }
}
