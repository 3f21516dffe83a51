//! `--poses`: where each cloud's pose comes from.

/// Where poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseMode {
    /// TF when it connects the clouds' frame to a world frame at the first cloud, else
    /// odometry.
    #[default]
    Auto,
    /// TF in the log.
    Tf,
    /// Scan matching alone; TF is not used for posing.
    Odometry,
    /// Scan matching, starting from TF's pose and guided by TF's motion between scans.
    TfInit,
}
