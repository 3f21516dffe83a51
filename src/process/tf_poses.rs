//! Poses from the log's TF: the transforms of `/tf` and `/tf_static`, looked up at each
//! cloud's stamp, once TF covers it.

use crate::input::{self, WorldFrame};
use crate::math::Isometry;
use crate::mcap_io::InputMessage;
use crate::names::WORLD_FRAME;
use crate::tf::{LookupError, TfBuffer, TfParams};

/// The longest a cloud waits for slow TF, in ns of log time.
pub const MAX_TF_WAIT_NS: u64 = 10_000_000_000;

/// The most clouds that wait for TF at once: they hold their points.
pub const MAX_WAITING: usize = 32;

/// A cloud waiting for its pose: what a source needs to know of it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Waiting<'a> {
    pub frame: &'a str,
    pub stamp_ns: u64,
    pub log_time: u64,
}

/// Poses from the log's TF.
pub(super) struct TfPoses {
    pub tf: TfBuffer,
    /// `--world-frame`, if given.
    asked: Option<String>,
    /// Decided at the first cloud posed.
    pub world: Option<WorldFrame>,
    /// How long a cloud waits for TF to cover its stamp, at the least.
    wait_ns: u64,
}

impl TfPoses {
    /// Poses from TF, in `asked` (else the frame [`input::world_frame`] decides).
    pub fn new(params: TfParams, asked: Option<String>, wait_ns: u64) -> Self {
        TfPoses {
            tf: TfBuffer::new(params),
            asked,
            world: None,
            wait_ns,
        }
    }

    /// Takes in a TF message; see [`input::take_tf`].
    pub fn take(&mut self, message: &InputMessage<'_>) -> Option<Vec<String>> {
        input::take_tf(&mut self.tf, message)
    }

    /// The world frame, deciding it at the first call: with a warning if it falls back to the
    /// root of TF's tree.
    pub fn world(&mut self, sensor_frame: &str) -> (String, Option<String>) {
        match &self.world {
            Some(world) => (world.name().to_string(), None),
            None => {
                let world = input::world_frame(self.asked.as_deref(), &self.tf, sensor_frame);
                let warning = world.warning();
                let name = world.name().to_string();
                self.world = Some(world);
                (name, warning)
            }
        }
    }

    /// The world frame decided so far (`world` if none yet).
    pub fn world_name(&self) -> &str {
        self.world.as_ref().map_or(WORLD_FRAME, |w| w.name())
    }

    /// `world_from_sensor` for a cloud in `frame` at `stamp_ns`.
    pub fn pose(&self, world: &str, frame: &str, stamp_ns: u64) -> Result<Isometry, LookupError> {
        self.tf.lookup(world, frame, stamp_ns)
    }

    /// Whether TF connects `frame` to a world frame at `stamp_ns` (the one asked for, `world`,
    /// or, with neither, the root of the frame's tree if that is another frame).
    pub fn connects(&self, frame: &str, stamp_ns: u64) -> bool {
        let world = input::world_frame(self.asked.as_deref(), &self.tf, frame);
        world.name() != frame && self.tf.lookup(world.name(), frame, stamp_ns).is_ok()
    }

    /// The world frame a waiting cloud can be posed in before one is decided: the one asked
    /// for, or `world` once TF has it (never a fallback root: TF may still bring `world`).
    fn candidate(&self, frame: &str) -> Option<String> {
        match &self.world {
            Some(world) => Some(world.name().to_string()),
            None => match input::world_frame(self.asked.as_deref(), &self.tf, frame) {
                WorldFrame::Root(_) => None,
                WorldFrame::World if !self.tf.has_frame(WORLD_FRAME) => None,
                world => Some(world.name().to_string()),
            },
        }
    }

    /// A cloud waits until TF reaches from its frame to the world frame and past its stamp, or
    /// until the log is `wait_ns` past it: twice the interval between the last two samples on
    /// its way for slow TF, or before a second sample up to [`MAX_TF_WAIT_NS`]; and no more
    /// than [`MAX_WAITING`] clouds wait.
    pub fn ready(&self, cloud: Waiting<'_>, now: u64, waiting: usize) -> bool {
        let world = self.candidate(cloud.frame);
        let wait = world.as_deref().map_or(self.wait_ns, |w| {
            let slow = self
                .tf
                .sample_interval(cloud.frame, w)
                .map_or(MAX_TF_WAIT_NS, |interval| interval.saturating_mul(2));
            self.wait_ns.max(slow.min(MAX_TF_WAIT_NS))
        });
        let forced = waiting > MAX_WAITING || now > cloud.log_time.saturating_add(wait);
        forced
            || world.is_some_and(|w| {
                w == cloud.frame || self.tf.covers(cloud.frame, &w, cloud.stamp_ns)
            })
    }
}
