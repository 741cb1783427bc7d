//! `vmsr eval explore`: the exploration evaluation of the paper's Table 1. Runs every method
//! from the same starts and headings, prints the table in Markdown and the output folder, and
//! writes `table.md`, `paired.md` (ours minus each other method, start by start),
//! `results.json` (all figures; the same seed gives the same bytes), `coverage-<method>.png`,
//! `affordance-entropy.png`, `consistency.json` and `timing.json`.

use super::output;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;
use vmsr_runtime::config::{Backend, Config, PrevAction};
use vmsr_sim::eval::consistency;
use vmsr_sim::eval::explore::{
    paper_horizon, run_protocol, BatchedAgent, Method, Protocol, ProtocolSettings, StartPool,
    PAPER_TEXT_STEPS, STARTS_PER_UNIT,
};
use vmsr_sim::eval::pictures;
use vmsr_sim::eval::table;
use vmsr_sim::splits;

#[derive(clap::Subcommand)]
pub enum Command {
    /// Table 1: ADT, max distance and collision rate of the baselines and the subroutines.
    Explore(ExploreArgs),
    /// PointGoal success rate, SPL, steps and collisions of a goal task's models.
    Goto(super::eval_goto::Args),
}

/// What `eval explore` writes into its folder (and one coverage picture per method).
const RESULTS: &[&str] = &[
    "table.md",
    "paired.md",
    "results.json",
    "affordance-entropy.png",
    "consistency.json",
    "timing.json",
];

#[derive(clap::Args)]
pub struct ExploreArgs {
    /// Config file (robot, camera, models).
    #[arg(long, default_value = "firmware_config/sim.toml")]
    pub config: PathBuf,
    /// A named building (see `vmsr sim list`).
    #[arg(long, default_value = "test", conflicts_with = "map")]
    pub building: String,
    /// A ROS map_server YAML to evaluate on instead of a named building.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// How starts, headings, the horizon and the figures are made: as the paper's code made
    /// its published numbers, or as its text describes.
    #[arg(long, value_enum, default_value_t = ProtocolArg::PaperCode)]
    pub protocol: ProtocolArg,
    /// Distinct start locations.
    #[arg(long, default_value_t = 100, value_parser = super::arg::count::<usize>(100_000))]
    pub starts: usize,
    /// Rollouts per start.
    #[arg(long, default_value_t = 5, value_parser = super::arg::count::<usize>(1000))]
    pub rollouts: usize,
    /// Steps per rollout; default: floor(sqrt(traversable 5 cm cells)) for the paper code,
    /// 408 for the paper text.
    #[arg(long, value_parser = super::arg::count::<u32>(super::arg::MAX_STEPS))]
    pub steps: Option<u32>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Threads (default: all cores). The results do not depend on it.
    #[arg(long, value_parser = super::arg::count::<usize>(super::arg::MAX_THREADS))]
    pub jobs: Option<usize>,
    /// Model folder; default: the config's `[agent] models`.
    #[arg(long)]
    pub models: Option<PathBuf>,
    /// The learned baselines' models: a folder holding `curiosity/subroutine.onnx` and
    /// `diayn/subroutine.onnx`; default: `baselines/` in the model folder, where it exists.
    #[arg(long)]
    pub baselines: Option<PathBuf>,
    /// Methods to run, comma-separated, of: random, forward-bias, always-forward, curiosity,
    /// diayn, uniform, ours; default: all whose models are there.
    #[arg(long, value_delimiter = ',', value_parser = method_name)]
    pub methods: Option<Vec<Method>>,
    /// What π is shown as its previous action after a collision: `chosen` (forward, the
    /// paper's code) or `happened` (stay: nothing moved); default: the config's `[agent]
    /// prev_action`.
    #[arg(long, value_enum)]
    pub prev_action: Option<PrevActionArg>,
    /// Also write the results JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Output folder; default `runs/eval-explore-<building>-<seed>/`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Starts of the consistency study (at most --starts).
    #[arg(long, default_value_t = 10, value_parser = super::arg::count::<usize>(100_000))]
    pub consistency_starts: usize,
    /// Rollouts per subroutine and start in the consistency study (split in two halves).
    #[arg(long, default_value_t = 8, value_parser = super::arg::count_from::<usize>(2, 1000))]
    pub consistency_rollouts: usize,
    /// Steps per consistency rollout.
    #[arg(long, default_value_t = 40, value_parser = super::arg::count::<u32>(super::arg::MAX_STEPS))]
    pub consistency_steps: u32,
    /// Lattice spacing of the affordance entropy picture, metres.
    #[arg(long, default_value_t = 1.0, value_parser = super::arg::lattice_spacing)]
    pub entropy_spacing: f32,
    /// The camera's look, instead of the config's `[sim] style`: `plain`, `heldout` (the look
    /// no randomised training frame had), `sample:N`.
    #[arg(long, value_parser = super::arg::style_name)]
    pub style: Option<String>,
}

fn method_name(s: &str) -> Result<Method, String> {
    Method::parse(s).ok_or_else(|| {
        let known: Vec<&str> = Method::ALL.iter().map(|m| m.flag()).collect();
        format!("unknown method `{s}`: expected one of {}", known.join(", "))
    })
}

/// `--prev-action`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PrevActionArg {
    /// The action π chose (the paper's code).
    Chosen,
    /// The move that happened: a blocked forward reads "stay".
    Happened,
}

impl From<PrevActionArg> for PrevAction {
    fn from(p: PrevActionArg) -> PrevAction {
        match p {
            PrevActionArg::Chosen => PrevAction::Chosen,
            PrevActionArg::Happened => PrevAction::Happened,
        }
    }
}

/// `--protocol`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ProtocolArg {
    /// Starts in rooms, one heading per start, horizon from the floor, union ADT.
    PaperCode,
    /// Starts anywhere, a heading per rollout, 408 steps, per-rollout means.
    PaperText,
}

impl From<ProtocolArg> for Protocol {
    fn from(p: ProtocolArg) -> Protocol {
        match p {
            ProtocolArg::PaperCode => Protocol::PaperCode,
            ProtocolArg::PaperText => Protocol::PaperText,
        }
    }
}

pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Explore(args) => explore(args),
        Command::Goto(args) => super::eval_goto::run(args),
    }
}

fn explore(args: ExploreArgs) -> anyhow::Result<()> {
    let mut config = Config::load(&args.config)?;
    if let Some(style) = &args.style {
        config.sim.style = style.clone();
    }
    if config.backend != Backend::Sim {
        bail!(
            "{}: backend is {:?}; `vmsr eval explore` runs in the simulator and needs backend = \"sim\"",
            args.config.display(),
            config.backend
        );
    }
    let models = args.models.clone().unwrap_or(config.agent.models.clone());
    anyhow::ensure!(
        models.is_dir(),
        "model folder {} does not exist (pass --models or set [agent] models in {})",
        models.display(),
        args.config.display()
    );
    let building = Arc::new(match &args.map {
        Some(map) => vmsr_runtime::map::rosmap::load(map)
            .with_context(|| format!("cannot load map {}", map.display()))?,
        None => splits::building(&args.building)
            .with_context(|| format!("cannot make building `{}`", args.building))?,
    });
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!("runs/eval-explore-{}-{}", building.name, args.seed))
    });
    // Every output (the folder's fixed names, --json) is checked against every input and
    // each other before anything is written or removed.
    let mut inputs = output::Inputs::new()
        .config(&args.config, &config)
        .folder(&models);
    if let Some(map) = &args.map {
        inputs = inputs.map(map);
    }
    let baselines = args.baselines.clone().or_else(|| {
        let inside = models.join("baselines");
        inside.is_dir().then_some(inside)
    });
    if let Some(b) = &baselines {
        anyhow::ensure!(
            b.is_dir(),
            "baselines folder {} does not exist",
            b.display()
        );
        inputs = inputs.folder(b);
    }
    // Asked for, in table order; by default every method whose models are there.
    let methods: Vec<Method> = match &args.methods {
        Some(list) => Method::ALL
            .into_iter()
            .filter(|m| list.contains(m))
            .collect(),
        None => Method::ALL
            .into_iter()
            .filter(
                |m| match m.baseline_model(baselines.as_deref().unwrap_or(Path::new(""))) {
                    None => true,
                    Some(path) => baselines.is_some() && path.is_file(),
                },
            )
            .collect(),
    };
    let mut outputs = output::Outputs::new(inputs);
    let mut names: Vec<String> = RESULTS.iter().map(|s| s.to_string()).collect();
    names.extend(methods.iter().map(|m| format!("coverage-{}.png", m.slug())));
    let folder = outputs.folder(
        "--out",
        &out,
        &names.iter().map(String::as_str).collect::<Vec<_>>(),
    )?;
    if let Some(json) = &args.json {
        outputs.file("--json", json)?;
    }
    // An earlier run's results go first: a run that fails leaves none of them behind.
    let _folder = folder.create()?;
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let protocol = Protocol::from(args.protocol);
    let horizon = paper_horizon(&building, config.robot.radius_m);
    let steps = match (args.steps, protocol) {
        (Some(steps), _) => steps,
        (None, Protocol::PaperText) => PAPER_TEXT_STEPS,
        (None, Protocol::PaperCode) => horizon.steps,
    };
    anyhow::ensure!(
        steps >= 1,
        "{}: the horizon floor(sqrt({} traversable cells)) is 0 steps; pass --steps",
        building.name,
        horizon.traversable_cells
    );
    let prev_action = args
        .prev_action
        .map_or(config.agent.prev_action, PrevAction::from);
    let settings = ProtocolSettings {
        protocol,
        starts: args.starts,
        rollouts: args.rollouts,
        steps,
        seed: args.seed,
        jobs,
        models: models.clone(),
        methods: methods.clone(),
        baselines: baselines.clone(),
        prev_action,
    };

    let total = (args.starts * args.rollouts * methods.len()) as u64;
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} rollouts ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let results = run_protocol(&building, &config, &settings, &|n| bar.inc(n))
        .with_context(|| format!("evaluating exploration in {}", building.name))?;
    bar.finish_and_clear();
    let protocol_s = started.elapsed().as_secs_f64();
    if results.start_pool == StartPool::AnyFreeNoRooms {
        eprintln!(
            "warning: {} has no room cell a robot fits in; starts were drawn from all free cells",
            building.name
        );
    }

    let rows = table::summarise(&results, args.seed);
    let md = table::markdown(&rows);
    write(&out.join("table.md"), md.as_bytes())?;
    let claims = table::ours_beats_baselines(&rows);
    let paired = table::paired_differences(&rows, args.seed);
    write(
        &out.join("paired.md"),
        table::paired_markdown(&paired).as_bytes(),
    )?;
    let per_rollout: Vec<serde_json::Value> = results
        .methods
        .iter()
        .zip(&results.results)
        .enumerate()
        .map(|(i, (m, per_start))| {
            serde_json::json!({
                "method": m.name(),
                "metrics": per_start.iter().map(|rs| rs.iter().map(|r| r.metrics).collect::<Vec<_>>()).collect::<Vec<_>>(),
                "union_adt_m": results.union_adt_m.get(i),
            })
        })
        .collect();
    let json = serde_json::json!({
        "building": building.name,
        "map": args.map,
        "seed": args.seed,
        "protocol": protocol,
        "prev_action": prev_action,
        "style": config.sim.style,
        "start_pool": results.start_pool,
        "starts": args.starts,
        "rollouts": args.rollouts,
        "steps": steps,
        "horizon": {
            "rule": "floor(sqrt(traversable cells)): 5 cm cells of the largest free component, eroded by the robot's radius",
            "traversable_cells": horizon.traversable_cells,
            "steps": horizon.steps,
            "used": args.steps.is_none() && protocol == Protocol::PaperCode,
        },
        "models": models,
        "baselines": baselines,
        "producer": results.producer,
        "num_subroutines": results.num_subroutines,
        "subroutine_length": results.subroutine_length,
        "robot": config.robot,
        "camera": config.camera,
        "start_poses": results.starts,
        "table": rows,
        "ours_beats_baselines": {
            "adt": claims[0], "max_distance": claims[1], "collision_rate": claims[2],
        },
        "paired_differences": paired,
        "rollouts_metrics": per_rollout,
        "software": format!("vmsr {}", env!("CARGO_PKG_VERSION")),
    });
    let json_text = format!("{json:#}\n");
    write(&out.join("results.json"), json_text.as_bytes())?;
    if let Some(path) = &args.json {
        write(path, json_text.as_bytes())?;
    }

    let pictures_started = Instant::now();
    for (m, per_start) in results.methods.iter().zip(&results.results) {
        let tracks: Vec<&[vmsr_runtime::Pose]> = per_start
            .iter()
            .flatten()
            .map(|r| r.poses.as_slice())
            .collect();
        let png = out.join(format!("coverage-{}.png", m.slug()));
        output::save_png(&png, &pictures::coverage(&building, &tracks))?;
    }
    let batch = STARTS_PER_UNIT.min(args.starts) * args.rollouts;
    let mut agent = BatchedAgent::load(&models, batch, &building, &config)
        .with_context(|| format!("loading models from {}", models.display()))?;
    let samples = pictures::affordance_entropy(
        &mut agent,
        &building,
        config.robot.radius_m,
        args.entropy_spacing,
        args.seed,
    )?;
    let (entropy_lo, entropy_hi) = pictures::entropy_range(&samples);
    let entropy_mean =
        samples.iter().map(|(_, e)| f64::from(*e)).sum::<f64>() / samples.len().max(1) as f64;
    let png = out.join("affordance-entropy.png");
    output::save_png(
        &png,
        &pictures::entropy_map(&building, &samples, args.entropy_spacing),
    )?;
    let by_place = pictures::entropy_by_place(&building, &samples);
    let consistency_starts = &results.starts[..args.consistency_starts.min(results.starts.len())];
    // The study over one subroutine period (T steps: the models' own, as the results hold none
    // when no subroutine method ran) and over --consistency-steps.
    let period = agent.subroutine_length().max(1) as u32;
    let mut study = |steps: u32| -> anyhow::Result<consistency::ConsistencyReport> {
        let tracks = consistency::run_study(
            &mut agent,
            &building,
            &config,
            consistency_starts,
            args.consistency_rollouts,
            steps,
            args.seed,
        )?;
        Ok(consistency::score(&tracks, steps))
    };
    let one_subroutine = study(period)?;
    let report = study(args.consistency_steps)?;
    let consistency_json = serde_json::json!({
        "consistency": report,
        "consistency_one_subroutine": one_subroutine,
        "affordance_entropy": {
            "samples": samples.len(),
            "spacing_m": args.entropy_spacing,
            "normalised_by": "ln K",
            "min": entropy_lo, "mean": entropy_mean, "max": entropy_hi,
            "by_place": by_place,
        },
    });
    write(
        &out.join("consistency.json"),
        format!("{consistency_json:#}\n").as_bytes(),
    )?;
    let extras_s = pictures_started.elapsed().as_secs_f64();
    let timing = serde_json::json!({
        "protocol_wall_s": protocol_s,
        "pictures_and_consistency_wall_s": extras_s,
        "jobs": jobs,
    });
    write(&out.join("timing.json"), format!("{timing:#}\n").as_bytes())?;

    outln!(
        "exploration in {} ({} protocol: {} starts x {} rollouts x {steps} steps, seed {}):",
        building.name,
        protocol.name(),
        args.starts,
        args.rollouts,
        args.seed
    )?;
    outln!(
        "horizon floor(sqrt({} traversable cells)) = {} steps{}\n",
        horizon.traversable_cells,
        horizon.steps,
        if args.steps.is_none() && protocol == Protocol::PaperCode {
            " (used)"
        } else {
            " (not used)"
        }
    )?;
    print!("{md}");
    outln!(
        "\ncollisions straight after a collision (the same forward into the same obstacle): {}",
        rows.iter()
            .map(|r| format!("{} {:.0} %", r.method, r.repeat_collisions_pct))
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    outln!("\nours minus each other method, start by start (paired bootstrap 95 %):\n")?;
    print!("{}", table::paired_markdown(&paired));
    for r in [&one_subroutine, &report] {
        outln!(
            "\nconsistency over {} steps: IoU same subroutine {:.2}, different subroutines {:.2} (paper 0.58 vs 0.42)",
            r.steps, r.same_subroutine_iou, r.different_subroutine_iou
        )?;
        for z in &r.per_subroutine {
            outln!(
                "  z {}: net displacement {:.2} m, net turn {:+.0}°",
                z.z,
                z.mean_net_displacement_m,
                z.mean_net_turn_deg
            )?;
        }
    }
    outln!(
        "affordance entropy / ln K at {} poses: min {entropy_lo:.3}, mean {entropy_mean:.3}, max {entropy_hi:.3}",
        samples.len()
    )?;
    let places: Vec<String> = by_place
        .iter()
        .map(|p| format!("{} {:.3} ({})", p.class, p.mean, p.samples))
        .collect();
    outln!("affordance entropy / ln K by place: {}", places.join(", "))?;
    let verdict = |ok: bool| if ok { "yes" } else { "NO" };
    outln!(
        "ours beats all baselines: ADT {}, max distance {}, collision rate {}",
        verdict(claims[0]),
        verdict(claims[1]),
        verdict(claims[2])
    )?;
    outln!(
        "protocol {:.1} s on {jobs} threads; pictures and consistency {:.1} s",
        protocol_s,
        extras_s
    )?;
    outln!("wrote {}", out.display())?;
    Ok(())
}

pub(crate) fn write(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    output::write_whole(path, bytes)
}
