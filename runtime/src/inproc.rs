//! `--mode inproc`: the five stage nodes and the recorder in this process, over the in-memory link, polled
//! in pipeline order on one thread, a worker of the tick pool ([`crate::threads`]). One pass of polls runs a tick in lockstep; in realtime the loop sleeps
//! until the plant's next deadline when every node waits.

use std::time::Instant;

use crate::error::RunError;
use crate::link::mem::MemLink;
use crate::node::{
    CheckerNode, CheckerPorts, Node, NodeError, OptimizerNode, OptimizerPorts, PlantNode, PlantPorts, Poll,
    PublisherNode, PublisherPorts, Recorder, RecorderPorts, SamplerNode, SamplerPorts,
};
use crate::options::{Clock, RunOptions};
use crate::outcome::RunOutcome;
use crate::scenario::Scenario;
use crate::stages::{
    BatchPlan, CheckerStage, DegradedPolicy, OptimizerStage, PlantStage, PublisherStage, SamplerStage,
};
use crate::summary::{End, Ending};

/// The pipeline in this process, every message buffer allocated by the link and reused.
pub struct InprocPipeline {
    clock: Clock,
    /// `--rt`: spin this long before the plant's deadline instead of sleeping through it.
    spin: Option<std::time::Duration>,
    plant: PlantNode,
    plant_ports: PlantPorts<MemLink>,
    publisher: PublisherNode<MemLink>,
    publisher_ports: PublisherPorts<MemLink>,
    sampler: SamplerNode<MemLink>,
    sampler_ports: SamplerPorts<MemLink>,
    checker: CheckerNode<MemLink>,
    checker_ports: CheckerPorts<MemLink>,
    optimizer: OptimizerNode<MemLink>,
    optimizer_ports: OptimizerPorts<MemLink>,
    recorder: Recorder<MemLink>,
    recorder_ports: RecorderPorts<MemLink>,
}

/// What one pass over the nodes did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Pass {
    busy: bool,
    /// The optimizer published a plan.
    planned: bool,
    /// The earliest deadline a waiting node gave.
    wake_at: Option<Instant>,
    /// The plant and the recorder are done: the run is over and recorded.
    over: bool,
}

impl InprocPipeline {
    pub fn new(scenario: &Scenario, options: &RunOptions) -> Result<Self, RunError> {
        let link = MemLink::new();
        let plant = PlantNode::new(
            PlantStage::new(scenario)?,
            DegradedPolicy::new(scenario),
            options.clock,
            scenario.discretization.ts,
        );
        let publisher = PublisherNode::new(PublisherStage::new(scenario, options.strategy));
        let sampler = SamplerNode::new(
            SamplerStage::new(scenario)?,
            options.clock,
            BatchPlan::of(scenario),
        );
        let checker = CheckerNode::new(CheckerStage::new(scenario)?);
        let optimizer = OptimizerNode::new(OptimizerStage::new(scenario, options.strategy)?);
        let recorder = Recorder::new(scenario);
        let batches = BatchPlan::of(scenario);
        let pipeline = Self {
            clock: options.clock,
            // (a malformed SAARTI_RT_SPIN_US: the stage processes refuse it; in process, no spin)
            spin: options.rt.then(crate::threads::spin_before_block).flatten(),
            plant_ports: plant.open(&link)?,
            publisher_ports: publisher.open(&link)?,
            sampler_ports: sampler.open(&link)?,
            checker_ports: checker.open(&link)?,
            optimizer_ports: optimizer.open(&link)?,
            recorder_ports: recorder.open(&link)?,
            plant,
            publisher,
            sampler,
            checker,
            optimizer,
            recorder,
        };
        // every message buffer of a tick made now, not on the first ticks
        link.reserve_samples(batches.count(), batches.per_batch);
        Ok(pipeline)
    }

    fn pass(&mut self) -> Result<Pass, NodeError> {
        let mut pass = Pass {
            busy: false,
            planned: false,
            wake_at: None,
            over: false,
        };
        let mut note = |poll: Poll| match poll {
            Poll::Busy => pass.busy = true,
            Poll::Idle { wake_at } => {
                pass.wake_at = match (pass.wake_at, wake_at) {
                    (Some(a), Some(b)) => Some(a.min(b)),
                    (a, b) => a.or(b),
                };
            }
            Poll::Done => {}
        };
        let plant = self.plant.poll(&self.plant_ports)?;
        note(plant);
        note(self.publisher.poll(&self.publisher_ports)?);
        note(self.sampler.poll(&self.sampler_ports)?);
        note(self.checker.poll(&self.checker_ports)?);
        let optimizer = self.optimizer.poll(&self.optimizer_ports)?;
        note(optimizer);
        // After the optimizer and before the plant's next state, so the recorder's work is in no tick's
        // cycle time.
        let recorder = self.recorder.poll(&self.recorder_ports)?;
        note(recorder);
        pass.over = plant == Poll::Done && recorder == Poll::Done;
        pass.planned = optimizer == Poll::Busy;
        Ok(pass)
    }

    /// One tick: run passes until the optimizer has published the plan of a new tick (or the run is
    /// over). In lockstep that is one pass: the plant applies the last tick's plan and publishes its new
    /// state, the stages plan for it, and the recorder records the tick that ended.
    pub fn tick(&mut self) -> Result<(), RunError> {
        crate::threads::on_tick_pool(|| self.tick_here())
    }

    fn tick_here(&mut self) -> Result<(), RunError> {
        loop {
            let tick = self.plant.state().header.tick;
            let pass = self.pass()?;
            if pass.over || pass.planned {
                return Ok(());
            }
            self.wait(pass, tick)?;
        }
    }

    /// When no node could do anything: sleep until the plant's deadline (realtime), or fail, because in
    /// lockstep every message of a tick is produced within one pass and nothing else will come.
    fn wait(&self, pass: Pass, tick: u64) -> Result<(), RunError> {
        if pass.busy {
            return Ok(());
        }
        match (self.clock, pass.wake_at) {
            (Clock::Realtime, Some(at)) => {
                // sleep to the deadline, or (--rt) to a spin before it, against a late timer wake-up
                let spin = self.spin.unwrap_or_default();
                std::thread::sleep(at.saturating_duration_since(Instant::now()).saturating_sub(spin));
                while Instant::now() < at {
                    core::hint::spin_loop();
                }
                Ok(())
            }
            _ => Err(RunError::Stalled { tick }),
        }
    }

    /// The plant's state of the current tick.
    pub fn state(&self) -> &msg::PlantStateMsg {
        self.plant.state()
    }

    /// What was recorded so far (a tick's record is complete once the next tick has started).
    pub fn recording(&self) -> &crate::node::Recording {
        self.recorder.recording()
    }

    /// Hand every complete record to `sink` as well (in tick order), e.g. to append it to a file.
    pub fn with_sink(mut self, sink: Box<dyn crate::record::RecordSink>) -> Self {
        self.recorder = self.recorder.with_sink(sink);
        self
    }

    /// Run to the end of the scenario, or until SIGINT/SIGTERM (when the process installed the transport's
    /// handler) or a write error of the sink ends it early; every tick recorded so far is kept.
    ///
    /// The loop runs on a worker of the tick pool ([`crate::threads::on_tick_pool`]), so the sampler's and
    /// the checker's parallel calls start on this thread instead of waking a pool and waiting for it.
    pub fn run(self) -> Result<(crate::node::Recording, Ending), RunError> {
        crate::threads::on_tick_pool(move || self.run_here())
    }

    fn run_here(mut self) -> Result<(crate::node::Recording, Ending), RunError> {
        let mut ending = Ending::default();
        loop {
            if transport::shutdown_requested() {
                ending.signal = transport::shutdown_signal();
                ending.abort = Some((End::Interrupted, "stopped by a signal".into()));
                break;
            }
            let tick = self.plant.state().header.tick;
            let pass = match self.pass() {
                Ok(pass) => pass,
                Err(e @ NodeError::Sink(_)) => {
                    ending.abort = Some((End::Failed, e.to_string()));
                    break;
                }
                Err(e) => return Err(e.into()),
            };
            if pass.over {
                break;
            }
            self.wait(pass, tick)?;
        }
        match self.recorder.finish(&self.recorder_ports) {
            Ok(()) => {}
            // the sink's writer reports an error of the last records here: the run failed, its records stay
            Err(e @ NodeError::Sink(_)) => {
                ending.abort = ending.abort.or(Some((End::Failed, e.to_string())));
            }
            Err(e) => return Err(e.into()),
        }
        Ok((self.recorder.into_recording(), ending))
    }
}

/// The closed loop in this process.
pub fn run_inproc(scenario: &Scenario, options: &RunOptions) -> Result<RunOutcome, RunError> {
    run_inproc_with(scenario, options, None)
}

/// The closed loop in this process, every record also handed to `sink`.
pub fn run_inproc_with(
    scenario: &Scenario,
    options: &RunOptions,
    sink: Option<Box<dyn crate::record::RecordSink>>,
) -> Result<RunOutcome, RunError> {
    if options.rt && !crate::threads::set_tick_pool_realtime() {
        tracing::warn!("--rt: the tick pool was started before this run; its threads stay as they are");
    }
    let mut pipeline = InprocPipeline::new(scenario, options)?;
    if let Some(sink) = sink {
        pipeline = pipeline.with_sink(sink);
    }
    let (recording, ending) = pipeline.run()?;
    RunOutcome::ended(scenario, options, recording, ending)
}
