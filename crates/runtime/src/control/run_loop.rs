//! The control loop: capture → preprocess → executor → `Base::execute` → log, generic over the
//! `Camera` and `Base` traits. On any error the base is told to stop before the error returns.
//! Buffers (frame, pose track) are allocated when the loop is built, not per tick.
//!
//! A base that reports telemetry ([`Base::telemetry`]: a robot's driver) has each step's
//! events and the battery after it in the step's log line; optional: a low-battery stop on
//! it, and a [`Progress`] callback that sees every step's line as it is logged.

use super::preprocess::{PreprocessError, Preprocessor};
use super::run_log::{RunLog, StepRecord};
use crate::action::Action;
use crate::executor::{Agent, AgentError, Chooser, Decision};
use crate::hal::{self, Base, Camera, Error as _, ErrorKind, Outcome};
use crate::pose::Pose;
use crate::telemetry::{Battery, EventCounts, Telemetry};
use image::RgbImage;
use std::io::Write;

/// Seconds the run log counts per tick where no clock is read (a simulated loop); a robot
/// logs wall-clock time instead ([`ControlLoop::with_wall_clock`]).
pub const NOMINAL_TICK_S: f64 = 1.0;

/// Captures retried after a camera timeout before the run stops.
pub const CAPTURE_RETRIES: u32 = 2;

/// Why the loop stopped early. The device errors keep their own types (and `kind()`).
#[derive(Debug, thiserror::Error)]
pub enum LoopError<CE: std::error::Error + 'static, BE: std::error::Error + 'static> {
    #[error("camera: {0}")]
    Camera(#[source] CE),
    #[error("base: {0}")]
    Base(#[source] BE),
    #[error("agent: {0}")]
    Agent(#[from] AgentError),
    #[error("preprocess: {0}")]
    Preprocess(#[from] PreprocessError),
    #[error("run log: {0}")]
    Log(#[source] std::io::Error),
    /// A goal is re-expressed from the pose estimate every tick: no estimate, no goal.
    #[error("base: no pose estimate, and a goal task needs one (wheels stopped)")]
    NoPose,
    /// A frame could not be kept ([`ControlLoop::with_frame_sink`]).
    #[error("recorded frames: {0}")]
    Frames(#[source] std::io::Error),
    /// The battery fell below the loop's minimum ([`ControlLoop::with_low_battery_stop`]).
    #[error(
        "battery at {percent} % ({} of {} mAh), below the {min_percent} % minimum (wheels stopped)",
        battery.charge_mah,
        battery.capacity_mah
    )]
    LowBattery {
        battery: Battery,
        percent: f64,
        min_percent: f64,
    },
}

impl<CE: hal::Error, BE: hal::Error> LoopError<CE, BE> {
    /// How the run ended, for whoever restarts it: a device's own kind, `Safety` for a base
    /// without a pose estimate, `Other` for the models and the log.
    pub fn kind(&self) -> ErrorKind {
        match self {
            LoopError::Camera(e) => e.kind(),
            LoopError::Base(e) => e.kind(),
            LoopError::NoPose => ErrorKind::Safety,
            _ => ErrorKind::Other,
        }
    }
}

/// What one tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick {
    pub decision: Decision,
    pub outcome: Outcome,
    pub pose: Option<Pose>,
}

impl Tick {
    /// The run-log line of this tick; `chooser_probs` is the executor's z softmax (α's or
    /// μ's), which an agent reports only on the step that drew z.
    pub fn record<'a>(
        &self,
        step: u32,
        time_s: f64,
        chooser_probs: Option<&'a [f32]>,
        goal: Option<[f32; 2]>,
    ) -> StepRecord<'a> {
        let d = &self.decision;
        StepRecord {
            step,
            time_s,
            z: d.z,
            new_subroutine: d.new_subroutine,
            affordance_probs: chooser_probs,
            action_probs: d.action_probs,
            action: d.action,
            outcome: self.outcome,
            pose: self.pose,
            goal,
            events: EventCounts::default(),
            battery: None,
        }
    }
}

/// What [`ControlLoop::act`] did: the move's outcome and the pose after it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Acted {
    pub outcome: Outcome,
    pub pose: Option<Pose>,
}

/// Called with every step's log line once it is written, and the steps the run plans (a
/// progress line on a terminal or a journal).
pub type Progress = Box<dyn FnMut(&StepRecord<'_>, u32)>;

/// Called with every step's number and the camera frame its decision was made on, as
/// captured (before preprocessing): `vmsr run --record-frames` keeps them for `vmsr replay`.
pub type FrameSink = Box<dyn FnMut(u32, &RgbImage) -> std::io::Result<()>>;

/// Counts and the pose track of one episode: the one episode accounting of every loop (the
/// control loop, the goal loop, the batched evaluations).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EpisodeReport {
    pub steps: u32,
    pub forwards: u32,
    /// Steps whose outcome was a collision: a blocked forward step in the simulator (the only
    /// move that can collide there), a bumper or a cliff on a robot, whatever the move.
    pub collisions: u32,
    /// Forward steps that collided: the paper's collision rate is these over `forwards` (the
    /// same as `collisions` in the simulator; on a robot a bump while turning is not one).
    pub forward_collisions: u32,
    /// Forward steps that collided straight after a step that collided: the same move into
    /// the same obstacle, nothing having moved in between (the view is the one that misled).
    pub repeat_forward_collisions: u32,
    /// Start pose then the pose after every step, where the base knows it.
    pub poses: Vec<Pose>,
    /// The loop's time cap ended the episode before its steps were done.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub time_capped: bool,
    /// The last step collided.
    #[serde(skip)]
    last_collided: bool,
}

impl EpisodeReport {
    /// An episode from `start`, with room for `steps` poses more.
    pub fn starting_at(start: Option<Pose>, steps: u32) -> EpisodeReport {
        let mut poses = Vec::with_capacity(steps as usize + 1);
        poses.extend(start);
        EpisodeReport {
            poses,
            ..EpisodeReport::default()
        }
    }

    /// The paper's collision rate: forward steps that collided over forward steps (0 for none).
    pub fn collision_rate(&self) -> f64 {
        if self.forwards == 0 {
            0.0
        } else {
            f64::from(self.forward_collisions) / f64::from(self.forwards)
        }
    }

    /// Counts one step and the pose after it.
    pub fn record(&mut self, action: Action, outcome: Outcome, pose: Option<Pose>) {
        self.steps += 1;
        let collided = outcome.is_collision();
        self.collisions += u32::from(collided);
        if action == Action::Forward {
            self.forwards += 1;
            self.forward_collisions += u32::from(collided);
            self.repeat_forward_collisions += u32::from(collided && self.last_collided);
        }
        self.last_collided = collided;
        self.poses.extend(pose);
    }
}

/// The loop over one camera and one base.
pub struct ControlLoop<C: Camera, B: Base> {
    camera: C,
    base: B,
    frame: RgbImage,
    /// Made for the agent of the first tick (none for a loop that only acts).
    preprocessor: Option<Preprocessor>,
    /// Seconds per tick, for the log's nominal time.
    tick_s: f64,
    /// Log wall-clock time instead (a real robot); nominal time keeps simulated logs
    /// byte-identical between runs.
    wall_clock: bool,
    /// When the last move ended: the next decision needs a frame captured after it.
    moved_at: Option<std::time::Instant>,
    /// Stop before a step when the battery is below this percentage (0: never).
    min_battery_percent: f64,
    /// End an episode, cleanly, before a step that would start this long after it began.
    time_cap: Option<std::time::Duration>,
    progress: Option<Progress>,
    frames: Option<FrameSink>,
}

impl<C: Camera, B: Base> ControlLoop<C, B> {
    /// A loop for `agent`'s input size; `frame_size` is the camera's (width, height).
    pub fn new<Ch: Chooser>(
        camera: C,
        base: B,
        agent: &Agent<Ch>,
        frame_size: (u32, u32),
        tick_s: f64,
    ) -> Self {
        let mut control = ControlLoop::without_nets(camera, base, frame_size, tick_s);
        control.preprocessor = Some(Preprocessor::new(agent.input_spec()));
        control
    }

    /// A loop for a policy that needs no nets (random interaction): [`ControlLoop::look`]
    /// and [`ControlLoop::act`] instead of ticks, under the same rules (a frame captured after
    /// the last move, the wheels stopped on any error, the battery and the time cap).
    pub fn without_nets(camera: C, base: B, frame_size: (u32, u32), tick_s: f64) -> Self {
        ControlLoop {
            camera,
            base,
            frame: RgbImage::new(frame_size.0, frame_size.1),
            preprocessor: None,
            tick_s,
            wall_clock: false,
            moved_at: None,
            min_battery_percent: 0.0,
            time_cap: None,
            progress: None,
            frames: None,
        }
    }

    /// Ends a run before its next step, wheels stopped, once the battery the base reports
    /// ([`Base::telemetry`]) is below `min_percent` (0: never; no telemetry or no reading:
    /// never).
    pub fn with_low_battery_stop(mut self, min_percent: f64) -> Self {
        self.min_battery_percent = min_percent;
        self
    }

    /// Ends an episode before any step that would start `cap` (wall-clock) or more after the
    /// episode began: the wheels stopped, the episode report marked
    /// [`EpisodeReport::time_capped`], no error. A step under way is finished first.
    pub fn with_time_cap(mut self, cap: std::time::Duration) -> Self {
        self.time_cap = Some(cap);
        self
    }

    /// Before a step of an episode that began at `started`, the loop's rules for going on:
    /// the time cap reached is `Ok(false)`, a clean end; a battery below the minimum is an
    /// error. Either way the wheels are told to stop.
    pub fn may_step(
        &mut self,
        started: std::time::Instant,
    ) -> Result<bool, LoopError<C::Error, B::Error>> {
        if self.time_cap.is_some_and(|cap| started.elapsed() >= cap) {
            self.base.stop().map_err(LoopError::Base)?;
            return Ok(false);
        }
        self.check_battery()?;
        Ok(true)
    }

    /// Hands every step's frame to `sink` before the step is logged; a frame that cannot be
    /// kept stops the wheels and ends the run.
    pub fn with_frame_sink(mut self, sink: FrameSink) -> Self {
        self.frames = Some(sink);
        self
    }

    /// Calls `progress` after every logged step.
    pub fn with_progress(mut self, progress: Progress) -> Self {
        self.progress = Some(progress);
        self
    }

    /// What the base has reported so far, where it reports anything ([`Base::telemetry`]).
    pub fn telemetry(&self) -> Option<Telemetry> {
        self.base.telemetry()
    }

    /// Before a step: a battery below the minimum stops the wheels and ends the run.
    fn check_battery(&mut self) -> Result<(), LoopError<C::Error, B::Error>> {
        if self.min_battery_percent <= 0.0 {
            return Ok(());
        }
        let Some(battery) = self.telemetry().and_then(|t| t.battery) else {
            return Ok(());
        };
        match battery.percent {
            Some(percent) if percent < self.min_battery_percent => {
                self.base.stop().map_err(LoopError::Base)?;
                Err(LoopError::LowBattery {
                    battery,
                    percent,
                    min_percent: self.min_battery_percent,
                })
            }
            _ => Ok(()),
        }
    }

    /// Adds to a step's line what the base reported since `before` (taken before the step).
    pub(crate) fn annotate(&self, record: &mut StepRecord<'_>, before: Option<Telemetry>) {
        if let (Some(before), Some(now)) = (before, self.telemetry()) {
            record.events = now.events.since(&before.events);
            record.battery = now.battery;
        }
    }

    /// Logs a step's line, then shows it; a log that cannot be written stops the wheels.
    pub(crate) fn log_step<W: Write>(
        &mut self,
        log: &mut RunLog<W>,
        record: &StepRecord<'_>,
        planned: u32,
    ) -> Result<(), LoopError<C::Error, B::Error>> {
        if let Err(e) = log.record(record) {
            let _ = self.base.stop();
            return Err(LoopError::Log(e));
        }
        if let Some(progress) = self.progress.as_mut() {
            progress(record, planned);
        }
        Ok(())
    }

    /// Logs seconds since the episode began instead of `step × tick_s`.
    pub fn with_wall_clock(mut self) -> Self {
        self.wall_clock = true;
        self
    }

    pub fn base(&self) -> &B {
        &self.base
    }

    pub fn base_mut(&mut self) -> &mut B {
        &mut self.base
    }

    /// Tells the base to stop now (best effort is the caller's choice).
    pub fn stop(&mut self) -> Result<(), B::Error> {
        self.base.stop()
    }

    /// The run log's time for `step`: nominal, or wall-clock seconds since `started`.
    pub(crate) fn log_time(&self, step: u32, started: std::time::Instant) -> f64 {
        if self.wall_clock {
            started.elapsed().as_secs_f64()
        } else {
            step as f64 * self.tick_s
        }
    }

    pub fn camera(&self) -> &C {
        &self.camera
    }

    /// The last captured frame.
    pub fn frame(&self) -> &RgbImage {
        &self.frame
    }

    pub fn into_parts(self) -> (C, B) {
        (self.camera, self.base)
    }

    /// One tick: capture, preprocess, decide, act.
    pub fn tick<Ch: Chooser>(
        &mut self,
        agent: &mut Agent<Ch>,
    ) -> Result<Tick, LoopError<C::Error, B::Error>> {
        let result = self.tick_inner(agent);
        self.stopped_on_error(result)
    }

    /// A frame captured after the last move ended (a stale one is skipped and waited past),
    /// asking again (wheels stopped) after a camera that timed out, up to [`CAPTURE_RETRIES`]
    /// times: a late frame is worth a wait, every other kind of camera error ends the run.
    fn capture(&mut self) -> Result<(), LoopError<C::Error, B::Error>> {
        let mut retries = 0;
        loop {
            let got = match self.moved_at {
                Some(t) => self.camera.capture_after(&mut self.frame, t),
                None => self.camera.capture(&mut self.frame),
            };
            match got {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == ErrorKind::Timeout && retries < CAPTURE_RETRIES => {
                    retries += 1;
                    self.base.stop().map_err(LoopError::Base)?;
                }
                Err(e) => return Err(LoopError::Camera(e)),
            }
        }
    }

    fn tick_inner<Ch: Chooser>(
        &mut self,
        agent: &mut Agent<Ch>,
    ) -> Result<Tick, LoopError<C::Error, B::Error>> {
        self.capture()?;
        let preprocessor = self
            .preprocessor
            .get_or_insert_with(|| Preprocessor::new(agent.input_spec()));
        preprocessor.write(&self.frame, agent.frame_mut()?)?;
        let decision = agent.step()?;
        let outcome = self.execute(decision.action)?;
        agent.observe(outcome);
        Ok(Tick {
            decision,
            outcome,
            pose: self.base.pose(),
        })
    }

    /// Executes `action`, noting when the move ended.
    fn execute(&mut self, action: Action) -> Result<Outcome, LoopError<C::Error, B::Error>> {
        let outcome = self.base.execute(action);
        // Also after a failed move: whatever the wheels did, a later frame must follow it.
        self.moved_at = Some(std::time::Instant::now());
        outcome.map_err(LoopError::Base)
    }

    /// Captures a frame ([`ControlLoop::frame`]) taken after the last move ended, if any;
    /// any error stops the wheels.
    pub fn look(&mut self) -> Result<(), LoopError<C::Error, B::Error>> {
        let result = self.capture();
        self.stopped_on_error(result)
    }

    /// Executes `action`, then captures the frame after it (settled: taken after the move
    /// ended) into [`ControlLoop::frame`]; the outcome and the pose after. Any error stops
    /// the wheels.
    pub fn act(&mut self, action: Action) -> Result<Acted, LoopError<C::Error, B::Error>> {
        let result = self.execute(action).and_then(|outcome| {
            self.capture()?;
            Ok(Acted {
                outcome,
                pose: self.base.pose(),
            })
        });
        self.stopped_on_error(result)
    }

    /// `result`, the wheels told to stop first where it is an error (best effort: the
    /// original error matters more than a failing stop).
    fn stopped_on_error<T>(
        &mut self,
        result: Result<T, LoopError<C::Error, B::Error>>,
    ) -> Result<T, LoopError<C::Error, B::Error>> {
        if result.is_err() {
            let _ = self.base.stop();
        }
        result
    }

    /// Runs an episode of `steps` ticks from the agent's reset state, logging every tick.
    pub fn run_episode<Ch: Chooser, W: Write>(
        &mut self,
        agent: &mut Agent<Ch>,
        steps: u32,
        log: &mut RunLog<W>,
    ) -> Result<EpisodeReport, LoopError<C::Error, B::Error>> {
        let mut report = EpisodeReport::default();
        self.run_episode_into(agent, steps, log, &mut report)?;
        Ok(report)
    }

    /// As [`ControlLoop::run_episode`], counting into `report` (reset first) as it goes, so
    /// that a run cut short (a stop signal, a safety stop) still has its steps so far.
    pub fn run_episode_into<Ch: Chooser, W: Write>(
        &mut self,
        agent: &mut Agent<Ch>,
        steps: u32,
        log: &mut RunLog<W>,
        report: &mut EpisodeReport,
    ) -> Result<(), LoopError<C::Error, B::Error>> {
        agent.reset();
        *report = EpisodeReport::starting_at(self.base.pose(), steps);
        let started = std::time::Instant::now();
        for step in 0..steps {
            if !self.may_step(started)? {
                report.time_capped = true;
                break;
            }
            let before = self.telemetry();
            let tick = self.tick(agent)?;
            if let Some(sink) = self.frames.as_mut() {
                if let Err(e) = sink(step, &self.frame) {
                    let _ = self.base.stop();
                    return Err(LoopError::Frames(e));
                }
            }
            let d = tick.decision;
            let mut record = tick.record(
                step,
                self.log_time(step, started),
                agent.chooser_probs(),
                None,
            );
            self.annotate(&mut record, before);
            self.log_step(log, &record, steps)?;
            report.record(d.action, tick.outcome, tick.pose);
        }
        log.flush().map_err(LoopError::Log)
    }
}
