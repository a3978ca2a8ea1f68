//! The topics of the pipeline, their service paths and their quality of service: the contract a reader in
//! any language opens a service with (the `transport` crate builds the services from it).

use core::fmt;

/// Most batches one tick may split its candidates into: the checker's queue holds a whole tick and the
/// checker may hold all of a tick's batches in place at once.
pub const MAX_BATCHES_PER_TICK: usize = 8;

/// Largest candidate slice a batch publisher may be opened with (the sampler's grid capacity,
/// `sampler::config::MAX_CANDIDATES`).
pub const MAX_CANDIDATES_PER_BATCH: usize = 4096;

/// Nodes (processes or in-process stages) that may open one service at a time: the five stages, the
/// runner's recorder, observers and tests with room to spare.
const MAX_NODES: usize = 16;

/// States `plant/state` keeps for a reader that connects late: a restarted publisher rebuilds its friction
/// estimate's delay line from them (the delay at Ts = 0.01 s is 10 ticks), so a scenario's estimator delay may
/// be at most `STATE_HISTORY - 1` ticks.
pub const STATE_HISTORY: usize = 16;

/// Ticks a recorder's queue holds on the per-tick topics: the recorder (a reader off the control path) may
/// fall this far behind before it loses a message, which it then reports as a gap.
pub const RECORDER_BUFFER: usize = 128;

/// The publish-subscribe topics of the pipeline (DESIGN section 9), each paired with an event service of the
/// same name for wake-ups.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// `plant/state`: [`crate::PlantStateMsg`], plant -> publisher, sampler, optimizer, recorder.
    PlantState,
    /// `scene`: [`crate::SceneMsg`], publisher -> sampler, checker, optimizer, recorder.
    Scene,
    /// `sampler/candidates`: slices of `model::Candidate` with a [`crate::CandidateBatchHeader`],
    /// sampler -> checker.
    Candidates,
    /// `checker/warm_start`: [`crate::WarmStartMsg`], checker -> optimizer, recorder.
    WarmStart,
    /// `optimizer/plan`: [`crate::PlanMsg`], optimizer -> plant, sampler, recorder.
    Plan,
    /// `telemetry`: [`crate::TelemetryMsg`], every stage -> recorder: compute times and hops per tick.
    Telemetry,
}

impl Topic {
    /// All topics in pipeline order.
    pub const ALL: [Topic; 6] = [
        Topic::PlantState,
        Topic::Scene,
        Topic::Candidates,
        Topic::WarmStart,
        Topic::Plan,
        Topic::Telemetry,
    ];

    /// The topics that carry the control loop (all but telemetry).
    pub const CONTROL: [Topic; 5] = [
        Topic::PlantState,
        Topic::Scene,
        Topic::Candidates,
        Topic::WarmStart,
        Topic::Plan,
    ];

    /// The service name below the namespace; also the key of the topic's hop histogram
    /// (`hops_us.<path>` in the run summary).
    pub const fn path(self) -> &'static str {
        match self {
            Topic::PlantState => "plant/state",
            Topic::Scene => "scene",
            Topic::Candidates => "sampler/candidates",
            Topic::WarmStart => "checker/warm_start",
            Topic::Plan => "optimizer/plan",
            Topic::Telemetry => "telemetry",
        }
    }

    /// The units and frames of the topic's payload, in one line for the service's `saarti.units` attribute
    /// (at most 256 bytes, iceoryx2's limit; field by field in docs/PIPELINE.md, "Payload layouts").
    pub const fn units(self) -> &'static str {
        match self {
            Topic::PlantState => {
                "SI; road frame: state [s m, d m, dpsi rad, psidot rad/s, vx m/s, vy m/s]; forces N; time s; mu 1"
            }
            Topic::Scene => {
                "SI; road frame: s, d m; curvature 1/m; obstacles (s, d, radius) m; U(mu): H [Fyf, Fx] <= h, h in N"
            }
            Topic::Candidates => {
                "SI; each candidate: d_T m, T s, a m/s^2; trajectory states as plant/state, inputs [Fyf N, Fx N]"
            }
            Topic::WarmStart => {
                "SI; candidate as sampler/candidates; cost 1; clearance m; counts of candidates"
            }
            Topic::Plan => {
                "SI; input [Fyf N, Fx N]; trajectory as sampler/candidates; slack [sigma_s m, sigma_d m, sigma_vx m/s]"
            }
            Topic::Telemetry => "latencies and compute times in ns (CLOCK_MONOTONIC); counts",
        }
    }

    /// Position in [`Topic::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The QoS of the topic's publish-subscribe service; its event service admits as many notifiers and
    /// listeners as the service has publishers and subscribers.
    pub const fn qos(self) -> Qos {
        // One message per tick per topic: a stage's queue of 4 rides out a late stage, history 1 lets a reader
        // that starts late (an observer, a restarted stage) see the last message at once, and the recorder's
        // queue of RECORDER_BUFFER keeps every tick while it writes.
        let small = Qos {
            max_publishers: 1,
            max_subscribers: 2,
            max_nodes: MAX_NODES,
            subscriber_buffer: 4,
            subscriber_max_buffer: RECORDER_BUFFER,
            history: 1,
            subscriber_max_borrowed: 2,
            publisher_max_loaned: 2,
            safe_overflow: true,
        };
        match self {
            // publisher, sampler, optimizer, recorder + 1 observer; a restarted publisher gets the states its
            // friction delay needs
            Topic::PlantState => Qos {
                max_subscribers: 5,
                history: STATE_HISTORY,
                ..small
            },
            // sampler, checker, optimizer, recorder + 1 observer
            Topic::Scene => Qos {
                max_subscribers: 5,
                ..small
            },
            // checker + 1 observer; a whole tick (up to MAX_BATCHES_PER_TICK batches) queued and held; the
            // history holds the last tick's batches, so a checker restarted mid-tick can check that tick
            // again (batches of older ticks it drops). No recorder.
            Topic::Candidates => Qos {
                max_subscribers: 2,
                subscriber_buffer: MAX_BATCHES_PER_TICK,
                subscriber_max_buffer: MAX_BATCHES_PER_TICK,
                history: MAX_BATCHES_PER_TICK,
                subscriber_max_borrowed: MAX_BATCHES_PER_TICK,
                publisher_max_loaned: 4,
                ..small
            },
            // optimizer, recorder + 1 observer
            Topic::WarmStart => Qos {
                max_subscribers: 3,
                ..small
            },
            // plant, sampler, recorder + 2 observers (the Python example, test subscribers)
            Topic::Plan => Qos {
                max_subscribers: 5,
                ..small
            },
            // one writer per stage; the recorder + 1 observer
            Topic::Telemetry => Qos {
                max_publishers: 5,
                max_subscribers: 2,
                ..small
            },
        }
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.path())
    }
}

/// The QoS of one topic: the same values are requested by every process that opens the service, so a
/// service left by another build is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Publishers the service admits: one writer per control topic and namespace (a second one is refused),
    /// one per stage on telemetry.
    pub max_publishers: usize,
    /// Subscribers the service admits: the pipeline's readers plus spare slots for observers and tests.
    /// Every slot costs `subscriber_max_buffer + subscriber_max_borrowed` samples of each publisher's
    /// segment.
    pub max_subscribers: usize,
    /// Nodes that may open the service at the same time.
    pub max_nodes: usize,
    /// Samples a stage's queue holds before the publisher overwrites the oldest (safe overflow).
    pub subscriber_buffer: usize,
    /// The largest queue a subscriber may ask for (the recorder's); the service is sized for it.
    pub subscriber_max_buffer: usize,
    /// Newest samples the publisher keeps for a subscriber that connects late (delivered on connect).
    pub history: usize,
    /// Samples a subscriber may hold (read in place) at the same time.
    pub subscriber_max_borrowed: usize,
    /// Samples a publisher may have loaned at the same time (for candidates the default of the batch
    /// publisher; it chooses its own).
    pub publisher_max_loaned: usize,
    /// Always true: a full subscriber queue drops its oldest sample instead of blocking the publisher.
    pub safe_overflow: bool,
}
