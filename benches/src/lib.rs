//! Helpers shared by the benchmarks and their helper binaries.
//!
//! [`sample_scene`]: the scene of the sample-and-check benchmark and its profiling driver.
//!
//! [`hop`]: the cross-process hop benchmark (`benches/hops.rs`) and its peer process (`hop_peer`,
//! `src/bin/hop_peer.rs`): the control protocol between the two, the sample payloads, and the serde mirrors
//! of the payload types that the Unix-socket baseline serialises.

pub mod hop {
    //! The hop benchmark's two processes: the bench (`benches/hops.rs`) and its peer (`hop_peer`).
    //!
    //! The bench starts the peer with one end of a `UnixStream` pair as the peer's stdin. That socket is the
    //! control channel ([`Command`] / [`Reply`], length-prefixed postcard frames) and, in the baseline
    //! case, the data channel too. For each case the bench sends [`Command::Setup`]; the peer opens its
    //! ports, answers [`Reply::Ready`] and echoes pings until a ping with tick [`STOP_TICK`] (iceoryx2) or an
    //! empty frame (socket) arrives, then answers [`Reply::Done`] with the one-way hops it measured from the
    //! pings' publish stamps. [`Command::Exit`] (or the bench's death) ends the peer.
    //!
    //! Pings and pongs:
    //! - fixed-size messages (`PlantStateMsg`, `SceneMsg`, `WarmStartMsg`, `PlanMsg`): the ping goes out on
    //!   the topic's service in the `ping` namespace, the peer answers with a message of the same type (a
    //!   copy of the one it received, written into its own loan) on the same topic in the `pong`
    //!   namespace;
    //! - candidate batches: the ping is a slice of `n` candidates with the `CandidateBatchHeader` user header
    //!   loaned in place; the peer reads it in place (header, first and last candidate) and answers with a
    //!   `PlantStateMsg` (the small message) carrying the tick and a checksum of what it read;
    //! - the baseline does the same over the socket with the serde mirrors of [`wire`], serialised with
    //!   postcard: the peer deserialises every ping completely and serialises its answer.

    use std::io::{self, Read, Write};

    use model::{
        ActuatorLimits, Candidate, CheckCounts, InputPolytope, Obstacle, Road, RoadConfig, Scene, Trajectory,
        VehicleParams,
    };
    use msg::{
        CandidateBatchHeader, CommandSource, LAYOUT_VERSION, MsgHeader, PlanMsg, PlantStateMsg, SceneMsg,
        WarmStartMsg,
    };
    use serde::de::DeserializeOwned;
    use serde::{Deserialize, Serialize};

    /// Tick of the ping that ends an iceoryx2 case.
    pub const STOP_TICK: u64 = u64::MAX;

    /// Horizon of the benchmark's trajectories (DESIGN section 11: N = 50).
    pub const HORIZON: usize = 50;

    /// Candidate batch sizes of the benchmark.
    pub const BATCH_SIZES: [u32; 4] = [64, 256, 1024, 4096];

    /// What one case sends.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    pub enum Payload {
        PlantState,
        Scene,
        WarmStart,
        Plan,
        /// A slice of this many candidates.
        Batch(u32),
    }

    impl Payload {
        /// Every payload of the benchmark, small to large.
        pub const ALL: [Payload; 8] = [
            Payload::PlantState,
            Payload::Scene,
            Payload::WarmStart,
            Payload::Plan,
            Payload::Batch(BATCH_SIZES[0]),
            Payload::Batch(BATCH_SIZES[1]),
            Payload::Batch(BATCH_SIZES[2]),
            Payload::Batch(BATCH_SIZES[3]),
        ];

        /// Name of the case, e.g. `PlantStateMsg` or `candidates_4096`.
        pub fn name(self) -> String {
            match self {
                Payload::PlantState => "PlantStateMsg".into(),
                Payload::Scene => "SceneMsg".into(),
                Payload::WarmStart => "WarmStartMsg".into(),
                Payload::Plan => "PlanMsg".into(),
                Payload::Batch(n) => format!("candidates_{n}"),
            }
        }

        /// Bytes of the ping's payload in shared memory (fixed-capacity layout; user header included).
        pub fn shm_bytes(self) -> usize {
            use core::mem::size_of;
            match self {
                Payload::PlantState => size_of::<PlantStateMsg>(),
                Payload::Scene => size_of::<SceneMsg>(),
                Payload::WarmStart => size_of::<WarmStartMsg>(),
                Payload::Plan => size_of::<PlanMsg>(),
                Payload::Batch(n) => size_of::<CandidateBatchHeader>() + n as usize * size_of::<Candidate>(),
            }
        }
    }

    /// How one case moves its messages.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
    pub enum Transport {
        /// the transport crate, waiting with `WaitMode::Event` (`spin: false`) or `WaitMode::Spin`.
        Iceoryx2 { spin: bool },
        /// postcard-serialised serde mirrors over the control `UnixStream`, length-prefixed.
        Socket,
    }

    /// Bench -> peer.
    #[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
    pub enum Command {
        /// Open the ports of a case (the iceoryx2 namespaces are unused by the socket transport).
        Setup {
            payload: Payload,
            transport: Transport,
            ping_namespace: String,
            pong_namespace: String,
        },
        /// Leave.
        Exit,
    }

    /// Peer -> bench.
    #[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
    pub enum Reply {
        /// The case's ports are open.
        Ready,
        /// The case ended; one-way hops of the pings the peer received (warm-up included), from the ping's
        /// publish stamp to the peer having it (for the socket: deserialised), ns.
        Done(HopStats),
        /// The case could not be run.
        Failed(String),
    }

    /// Summary of the one-way hops one side measured from publish stamps.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct HopStats {
        pub count: u64,
        pub median_ns: u64,
        pub p99_ns: u64,
    }

    impl HopStats {
        /// Sorts `hops` and summarises them.
        pub fn from_hops(hops: &mut [u64]) -> Self {
            if hops.is_empty() {
                return Self::default();
            }
            hops.sort_unstable();
            let at = |q: f64| hops[((hops.len() - 1) as f64 * q).round() as usize];
            Self {
                count: hops.len() as u64,
                median_ns: at(0.5),
                p99_ns: at(0.99),
            }
        }
    }

    /// Writes `value` as one frame (u32 little-endian length, then postcard bytes) with a single write,
    /// reusing `buf`.
    pub fn write_frame<T: Serialize>(out: &mut impl Write, buf: &mut Vec<u8>, value: &T) -> io::Result<()> {
        buf.clear();
        buf.extend_from_slice(&[0; 4]);
        let mut owned = postcard::to_extend(value, core::mem::take(buf)).map_err(io::Error::other)?;
        let len = u32::try_from(owned.len() - 4).map_err(io::Error::other)?;
        owned[..4].copy_from_slice(&len.to_le_bytes());
        let result = out.write_all(&owned);
        *buf = owned;
        result
    }

    /// Writes the empty frame that ends a socket case.
    pub fn write_stop_frame(out: &mut impl Write) -> io::Result<()> {
        out.write_all(&0u32.to_le_bytes())
    }

    /// Reads one frame's bytes into `buf`; `false` for the empty frame.
    pub fn read_frame_bytes(input: &mut impl Read, buf: &mut Vec<u8>) -> io::Result<bool> {
        let mut len = [0; 4];
        input.read_exact(&mut len)?;
        let len = u32::from_le_bytes(len) as usize;
        // Same length as last time (the steady state of a case): no zeroing.
        buf.resize(len, 0);
        input.read_exact(buf)?;
        Ok(len > 0)
    }

    /// Reads and decodes one non-empty frame.
    pub fn read_frame<T: DeserializeOwned>(input: &mut impl Read, buf: &mut Vec<u8>) -> io::Result<T> {
        if !read_frame_bytes(input, buf)? {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "unexpected empty frame",
            ));
        }
        decode(buf)
    }

    /// Decodes postcard bytes.
    pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> io::Result<T> {
        postcard::from_bytes(bytes).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))
    }

    // ---------------------------------------------------------------------------------------------------
    // Sample payloads: plausible values, N = HORIZON, every field in use set.

    fn header(tick: u64) -> MsgHeader {
        MsgHeader {
            compute_time_ns: 123_456,
            ..MsgHeader::new(tick)
        }
    }

    fn counts() -> CheckCounts {
        CheckCounts {
            total: 1009,
            feasible: 612,
            friction: 201,
            actuator: 37,
            off_road: 98,
            collision: 143,
            negative_speed: 0,
            malformed: 0,
        }
    }

    /// A trajectory of [`HORIZON`] steps along a lane change at 20 m/s.
    pub fn sample_trajectory(seed: u32) -> Trajectory {
        let mut t = Trajectory::zeroed();
        t.len = HORIZON as u32;
        let offset = f64::from(seed % 97) * 0.01;
        for (k, x) in t.states.iter_mut().take(HORIZON + 1).enumerate() {
            let s = k as f64 * 0.05;
            *x = [
                20.0 * s,
                3.5 * (s / 2.5).min(1.0) + offset,
                0.01 * s,
                0.002,
                20.0 - 0.1 * s,
                0.05,
            ];
        }
        for (k, u) in t.inputs.iter_mut().take(HORIZON).enumerate() {
            *u = [1500.0 - 10.0 * k as f64, -800.0 + offset];
        }
        t
    }

    /// Candidate `index` of a sampled grid.
    pub fn sample_candidate(index: u32) -> Candidate {
        Candidate {
            index,
            origin: 0,
            lateral_target: -3.0 + f64::from(index % 13) * 0.5,
            duration: 1.0 + f64::from(index % 7) * 0.25,
            acceleration: -4.0 + f64::from(index % 11) * 0.8,
            trajectory: sample_trajectory(index),
        }
    }

    pub fn sample_plant_state(tick: u64) -> PlantStateMsg {
        PlantStateMsg {
            header: header(tick),
            time: tick as f64 * 0.05,
            state: [12.3, 0.4, 0.02, 0.01, 19.8, 0.1],
            last_command: [1500.0, -800.0],
            actual_forces: [1490.0, 1210.0, -400.0, -395.0],
            steer: 0.012,
            min_road_margin: 1.2,
            min_obstacle_clearance: 3.4,
            mu_act: 0.8,
            command_mu: 0.8,
            command_plan_tick: tick.saturating_sub(1),
            command_source: CommandSource::Plan as u32,
            accident: 0,
        }
    }

    /// The default scenario's scene: one straight road piece and one obstacle.
    pub fn sample_scene(tick: u64) -> SceneMsg {
        let road = Road::new(&RoadConfig::default());
        let obstacles = [Obstacle {
            s: 40.0,
            d: 0.0,
            radius: 1.5,
        }];
        SceneMsg {
            header: header(tick),
            scene: Scene::new(road, &obstacles, 0.8, 0.0),
            input_set: InputPolytope::new(&VehicleParams::default(), &ActuatorLimits::default(), 0.8, 16),
        }
    }

    pub fn sample_warm_start(tick: u64) -> WarmStartMsg {
        WarmStartMsg {
            header: header(tick),
            candidate: sample_candidate(417),
            cost: 1234.5,
            feasible: 1,
            _pad: 0,
            min_clearance: 2.1,
            counts: counts(),
        }
    }

    pub fn sample_plan(tick: u64) -> PlanMsg {
        PlanMsg {
            header: header(tick),
            input: [1500.0, -800.0],
            mu: 0.8,
            trajectory: sample_trajectory(1),
            status: 0,
            iterations: 12,
            fallback: 0,
            qp_solver: 1,
            slack: [0.0, 0.01, 0.0],
            cost: 1100.25,
        }
    }

    /// What the peer reads of a batch in place and sends back (in `state[0]` of its answer): touches the
    /// header, the first and the last candidate.
    pub fn batch_checksum(header: &CandidateBatchHeader, first: &Candidate, last: &Candidate) -> f64 {
        let n = (last.trajectory.len as usize).min(model::MAX_HORIZON);
        f64::from(header.total_candidates)
            + f64::from(first.index)
            + f64::from(last.index)
            + first.trajectory.states[0][4]
            + last.trajectory.states[n][1]
    }

    // ---------------------------------------------------------------------------------------------------

    pub mod wire {
        //! Serde mirrors of the payload types for the socket baseline. The repr(C) types have no serde
        //! derives; these carry the same content as a serde design would send it: fixed-size fields as
        //! they are, fixed-capacity arrays cut to the length in use (trajectories: N + 1 states and N
        //! inputs; the scene: its road pieces and obstacles), so the baseline never sends padding.

        use super::*;

        /// Access to the [`HeaderW`] every mirror starts with.
        pub trait Wire: Serialize + DeserializeOwned {
            fn header(&self) -> &HeaderW;
            fn header_mut(&mut self) -> &mut HeaderW;
        }

        macro_rules! wire {
            ($($t:ty),*) => {$(
                impl Wire for $t {
                    fn header(&self) -> &HeaderW {
                        &self.header
                    }
                    fn header_mut(&mut self) -> &mut HeaderW {
                        &mut self.header
                    }
                }
            )*};
        }
        wire!(PlantStateW, SceneW, WarmStartW, PlanW);

        impl Wire for BatchW {
            fn header(&self) -> &HeaderW {
                &self.header.header
            }
            fn header_mut(&mut self) -> &mut HeaderW {
                &mut self.header.header
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct HeaderW {
            pub tick: u64,
            pub publish_time_ns: u64,
            pub compute_time_ns: u64,
            pub layout_version: u32,
            pub flags: u32,
        }

        impl From<&MsgHeader> for HeaderW {
            fn from(h: &MsgHeader) -> Self {
                Self {
                    tick: h.tick,
                    publish_time_ns: h.publish_time_ns,
                    compute_time_ns: h.compute_time_ns,
                    layout_version: h.layout_version,
                    flags: h.flags,
                }
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct PlantStateW {
            pub header: HeaderW,
            pub time: f64,
            pub state: [f64; 6],
            pub last_command: [f64; 2],
            pub actual_forces: [f64; 4],
            pub steer: f64,
            pub min_road_margin: f64,
            pub min_obstacle_clearance: f64,
            pub mu_act: f64,
            pub command_mu: f64,
            pub command_plan_tick: u64,
            pub command_source: u32,
            pub accident: u32,
        }

        impl From<&PlantStateMsg> for PlantStateW {
            fn from(m: &PlantStateMsg) -> Self {
                Self {
                    header: (&m.header).into(),
                    time: m.time,
                    state: m.state,
                    last_command: m.last_command,
                    actual_forces: m.actual_forces,
                    steer: m.steer,
                    min_road_margin: m.min_road_margin,
                    min_obstacle_clearance: m.min_obstacle_clearance,
                    mu_act: m.mu_act,
                    command_mu: m.command_mu,
                    command_plan_tick: m.command_plan_tick,
                    command_source: m.command_source,
                    accident: m.accident,
                }
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct SceneW {
            pub header: HeaderW,
            pub mu: f64,
            pub s_ref: f64,
            pub d_min: f64,
            pub d_max: f64,
            /// `[s_start, curvature, x_start, y_start, heading_start]` of the pieces in use.
            pub segments: Vec<[f64; 5]>,
            /// `[s, d, radius]` of the obstacles in use.
            pub obstacles: Vec<[f64; 3]>,
            /// U(mu_t): `[n_Fyf, n_Fx, h]` of the rows in use.
            pub input_set: Vec<[f64; 3]>,
        }

        impl From<&SceneMsg> for SceneW {
            fn from(m: &SceneMsg) -> Self {
                let road = &m.scene.road;
                let pieces = (road.segment_count as usize).min(road.segments.len());
                Self {
                    header: (&m.header).into(),
                    mu: m.scene.mu,
                    s_ref: m.scene.s_ref,
                    d_min: road.d_min,
                    d_max: road.d_max,
                    segments: road.segments[..pieces]
                        .iter()
                        .map(|s| [s.s_start, s.curvature, s.x_start, s.y_start, s.heading_start])
                        .collect(),
                    obstacles: m.scene.obstacles().iter().map(|o| [o.s, o.d, o.radius]).collect(),
                    input_set: (0..m.input_set.rows().min(m.input_set.offsets.len()))
                        .map(|i| {
                            let (n, h) = m.input_set.row(i);
                            [n[0], n[1], h]
                        })
                        .collect(),
                }
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct TrajectoryW {
            pub states: Vec<[f64; 6]>,
            pub inputs: Vec<[f64; 2]>,
        }

        impl From<&Trajectory> for TrajectoryW {
            fn from(t: &Trajectory) -> Self {
                let n = t.steps().min(model::MAX_HORIZON);
                Self {
                    states: t.states[..=n].to_vec(),
                    inputs: t.inputs[..n].to_vec(),
                }
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct CandidateW {
            pub index: u32,
            pub origin: u32,
            pub lateral_target: f64,
            pub duration: f64,
            pub acceleration: f64,
            pub trajectory: TrajectoryW,
        }

        impl From<&Candidate> for CandidateW {
            fn from(c: &Candidate) -> Self {
                Self {
                    index: c.index,
                    origin: c.origin,
                    lateral_target: c.lateral_target,
                    duration: c.duration,
                    acceleration: c.acceleration,
                    trajectory: (&c.trajectory).into(),
                }
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct CountsW {
            pub total: u32,
            pub feasible: u32,
            pub friction: u32,
            pub actuator: u32,
            pub off_road: u32,
            pub collision: u32,
            pub negative_speed: u32,
        }

        impl From<&CheckCounts> for CountsW {
            fn from(c: &CheckCounts) -> Self {
                Self {
                    total: c.total,
                    feasible: c.feasible,
                    friction: c.friction,
                    actuator: c.actuator,
                    off_road: c.off_road,
                    collision: c.collision,
                    negative_speed: c.negative_speed,
                }
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct WarmStartW {
            pub header: HeaderW,
            pub candidate: CandidateW,
            pub cost: f64,
            pub feasible: u32,
            pub min_clearance: f64,
            pub counts: CountsW,
        }

        impl From<&WarmStartMsg> for WarmStartW {
            fn from(m: &WarmStartMsg) -> Self {
                Self {
                    header: (&m.header).into(),
                    candidate: (&m.candidate).into(),
                    cost: m.cost,
                    feasible: m.feasible,
                    min_clearance: m.min_clearance,
                    counts: (&m.counts).into(),
                }
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct PlanW {
            pub header: HeaderW,
            pub input: [f64; 2],
            pub mu: f64,
            pub trajectory: TrajectoryW,
            pub status: u32,
            pub iterations: u32,
            pub fallback: u32,
            pub qp_solver: u32,
            pub slack: [f64; 3],
            pub cost: f64,
        }

        impl From<&PlanMsg> for PlanW {
            fn from(m: &PlanMsg) -> Self {
                Self {
                    header: (&m.header).into(),
                    input: m.input,
                    mu: m.mu,
                    trajectory: (&m.trajectory).into(),
                    status: m.status,
                    iterations: m.iterations,
                    fallback: m.fallback,
                    qp_solver: m.qp_solver,
                    slack: m.slack,
                    cost: m.cost,
                }
            }
        }

        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct BatchHeaderW {
            pub header: HeaderW,
            pub batch: u32,
            pub batch_count: u32,
            pub first_index: u32,
            pub total_candidates: u32,
        }

        impl From<&CandidateBatchHeader> for BatchHeaderW {
            fn from(h: &CandidateBatchHeader) -> Self {
                Self {
                    header: (&h.header).into(),
                    batch: h.batch,
                    batch_count: h.batch_count,
                    first_index: h.first_index,
                    total_candidates: h.total_candidates,
                }
            }
        }

        /// A whole candidate batch: header and every candidate's content.
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        pub struct BatchW {
            pub header: BatchHeaderW,
            pub candidates: Vec<CandidateW>,
        }

        /// The batch of `n` sample candidates for tick `tick`.
        pub fn sample_batch(tick: u64, n: u32) -> BatchW {
            BatchW {
                header: (&batch_header(tick, n)).into(),
                candidates: (0..n).map(|i| (&sample_candidate(i)).into()).collect(),
            }
        }

        /// [`batch_checksum`] of a deserialised batch.
        pub fn batch_checksum_w(batch: &BatchW) -> f64 {
            let (Some(first), Some(last)) = (batch.candidates.first(), batch.candidates.last()) else {
                return f64::NAN;
            };
            let n = last.trajectory.states.len().saturating_sub(1);
            f64::from(batch.header.total_candidates)
                + f64::from(first.index)
                + f64::from(last.index)
                + first.trajectory.states.first().map_or(f64::NAN, |x| x[4])
                + last.trajectory.states.get(n).map_or(f64::NAN, |x| x[1])
        }
    }

    /// The header of a one-batch tick of `n` candidates.
    pub fn batch_header(tick: u64, n: u32) -> CandidateBatchHeader {
        CandidateBatchHeader {
            header: MsgHeader {
                layout_version: LAYOUT_VERSION,
                ..MsgHeader::new(tick)
            },
            batch: 0,
            batch_count: 1,
            first_index: 0,
            total_candidates: n,
        }
    }
}

pub mod sample_scene {
    //! The scene of the sample-and-check benchmark (`benches/sample_check.rs`) and its profiling driver
    //! (`src/bin/sample_check_profile.rs`): the R = 100 m curve at 15 m/s on the wet road (mu 0.55), the
    //! car at steady cornering, one obstacle on the line `obstacle_ds` m ahead, a first tick's warm start
    //! as the previous plan.

    use model::{
        ActuatorLimits, Candidate, CostWeights, Discretization, InputPolytope, Obstacle, Road, RoadConfig,
        Scene, Trajectory, VehicleParams,
    };
    use sampler::{Checker, CheckerConfig, FirstFailures, Sampler, SamplerConfig, Selection};

    pub const MU: f64 = 0.55;
    pub const CURVATURE: f64 = 0.01;
    pub const SPEED: f64 = 15.0;
    /// Batches per tick, as the runtime sends them.
    pub const BATCHES: usize = 4;

    pub struct Tick {
        pub sampler: Sampler,
        pub checker: Checker,
        pub scene: Scene,
        pub polytope: InputPolytope,
        pub state: model::State,
        pub last_input: model::Input,
        pub previous: Trajectory,
        pub batch: Vec<Candidate>,
        /// Pass 1's first-failure steps, kept from tick to tick as the checker stage keeps them.
        pub first_failures: FirstFailures,
    }

    pub fn setup(obstacle_ds: f64, config: &SamplerConfig) -> Tick {
        let vehicle = VehicleParams::default();
        let trim =
            plant::steady_cornering(&vehicle, SPEED, CURVATURE, MU).expect("the curve can be held at 15 m/s");
        let road = Road::new(&RoadConfig::constant_curvature(CURVATURE));
        let obstacle = Obstacle {
            s: obstacle_ds,
            d: 0.0,
            radius: 1.0,
        };
        let scene = Scene::new(road, &[obstacle], MU, 0.0);
        let mut sampler = Sampler::new(config, vehicle, Discretization::default()).expect("a valid sampler");
        let checker = Checker::new(&CheckerConfig::default(), vehicle, CostWeights::default())
            .expect("default checker");
        let polytope = InputPolytope::new(&vehicle, &ActuatorLimits::default(), MU, 16);
        // A first tick without a previous plan; its warm start plays the optimizer's previous plan after.
        sampler.prepare(&trim.state, &trim.command, &scene, None).unwrap();
        let mut batch = vec![Candidate::zeroed(); config.max_candidates()];
        let n = sampler.candidate_count();
        sampler.generate(0, &mut batch[..n]).unwrap();
        let mut selection = Selection::new();
        checker.check_full(&batch[..n], &scene, &polytope, &mut selection);
        let previous = selection.chosen_in(&batch[..n]).expect("a warm start").trajectory;
        Tick {
            sampler,
            checker,
            scene,
            polytope,
            state: trim.state,
            last_input: trim.command,
            previous,
            first_failures: FirstFailures::with_capacity(batch.len()),
            batch,
        }
    }

    impl Tick {
        pub fn prepare(&mut self) {
            self.sampler
                .prepare(&self.state, &self.last_input, &self.scene, Some(&self.previous))
                .unwrap();
        }

        /// The fast path: screen the batches one after another, then finish over all of them.
        pub fn check(&mut self, parallel: bool) -> Selection {
            let mut selection = Selection::new();
            let size = self.batch.len().div_ceil(BATCHES);
            let (scene, polytope) = (&self.scene, &self.polytope);
            let first_failures = &mut self.first_failures;
            first_failures.clear();
            for batch in self.batch.chunks(size) {
                if parallel {
                    self.checker
                        .screen(batch, scene, polytope, &mut selection, first_failures);
                } else {
                    self.checker
                        .screen_serial(batch, scene, polytope, &mut selection, first_failures);
                }
            }
            let batches = self.batch.chunks(size);
            let chosen = if parallel {
                self.checker
                    .finish(batches, first_failures, scene, polytope, &mut selection)
            } else {
                self.checker
                    .finish_serial(batches, first_failures, scene, polytope, &mut selection)
            };
            std::hint::black_box(chosen);
            selection
        }

        /// Prepare, generate and check the tick with the two stages overlapped: the checker screens batch `i`
        /// while the sampler fills batch `i + 1` (`rayon::join` on the tick pool), as the two processes do in
        /// ipc mode.
        pub fn tick_overlapped(&mut self) -> Selection {
            self.prepare();
            let size = self.batch.len().div_ceil(BATCHES);
            let (sampler, checker) = (&self.sampler, &self.checker);
            let (scene, polytope) = (&self.scene, &self.polytope);
            let mut selection = Selection::new();
            let first_failures = &mut self.first_failures;
            first_failures.clear();
            let mut batches: Vec<&mut [Candidate]> = self.batch.chunks_mut(size).collect();
            sampler.generate_parallel(0, batches[0]).unwrap();
            for i in 0..batches.len() {
                let (done, rest) = batches.split_at_mut(i + 1);
                let current: &[Candidate] = done[i];
                let selection = &mut selection;
                let first_failures = &mut *first_failures;
                rayon::join(
                    || {
                        if let Some(next) = rest.first_mut() {
                            sampler.generate_parallel((i + 1) * size, next).unwrap();
                        }
                    },
                    || checker.screen(current, scene, polytope, selection, first_failures),
                );
            }
            std::hint::black_box(checker.finish(
                self.batch.chunks(size),
                first_failures,
                scene,
                polytope,
                &mut selection,
            ));
            selection
        }

        /// The reference full check.
        pub fn check_full(&self, parallel: bool) -> Selection {
            let mut selection = Selection::new();
            if parallel {
                self.checker
                    .check_full(&self.batch, &self.scene, &self.polytope, &mut selection);
            } else {
                self.checker
                    .check_full_serial(&self.batch, &self.scene, &self.polytope, &mut selection);
            }
            selection
        }

        pub fn generate(&mut self, parallel: bool) {
            if parallel {
                self.sampler.generate_parallel(0, &mut self.batch).unwrap();
            } else {
                self.sampler.generate(0, &mut self.batch).unwrap();
            }
        }
    }
}
