//! `kamae-builder`: the maintainers' command line tool. A thin layer over the
//! [`kamae_builder`] library; see `kamae-builder --help`.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use kamae_builder::build::{self, BuildOptions, MetaTexts};
use kamae_builder::{inspect, query};
use kamae_core::{Database, View, ViewSet};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Kamae's maintainers' tool: build the pose database from ASF/AMC motion capture, and look
/// into one.
#[derive(Parser, Debug)]
#[command(name = "kamae-builder", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Build a database from folders of ASF/AMC files (SUBJECT_TRIAL.amc beside SUBJECT.asf)
    /// and BVH files, in any mix.
    Build(BuildArgs),
    /// Show a database's counts, views, build parameters, sources, provenance and size.
    Info {
        /// The database file.
        file: PathBuf,
    },
    /// Answer JSON-lines queries from standard input, one JSON line each on standard output.
    Query {
        /// The database file.
        file: PathBuf,
    },
    /// Write every pose as a JSON line: id, source and the ten joints in metres (y up).
    Dump {
        /// The database file.
        file: PathBuf,
    },
    /// Draw one pose with the thumbnail renderer into a PNG file.
    Render {
        /// The database file.
        file: PathBuf,
        /// The pose id.
        #[arg(long)]
        pose: u32,
        /// The view: `azimuth,elevation[,roll]` in degrees (0,0 is the front).
        #[arg(long, value_parser = parse_view, default_value = "0,0", allow_hyphen_values = true)]
        view: View,
        /// Image width and height, pixels.
        #[arg(long, default_value_t = 256)]
        size: u32,
        /// The PNG file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Measure retrieval quality with simulated sketches and write a Markdown report.
    Eval(EvalArgs),
    /// Export a pose, or the motion around it, as a BVH file for Blender, Maya and others.
    Bvh(BvhArgs),
}

#[derive(clap::Args, Debug)]
struct BvhArgs {
    /// The database file.
    db: PathBuf,
    /// The pose id (as `query` and `dump` give it).
    #[arg(long)]
    pose: u32,
    /// Export the pose's trial from S seconds before the pose to S seconds after it, at the
    /// database's sampling, as captured; without it one frame.
    #[arg(long, value_name = "S")]
    clip_seconds: Option<f32>,
    /// The BVH file to write (atomically); without it, standard output.
    #[arg(long)]
    output: Option<PathBuf>,
    /// Also write the ten joints of every frame (metres, to 0.01 mm, in the BVH file's frame)
    /// as JSON: the reference to check an importer against.
    #[arg(long, value_name = "F")]
    joints_json: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct EvalArgs {
    /// The database to evaluate (built from `--input`).
    db: PathBuf,
    /// The folders the database was built from (its source trials).
    #[arg(long, required = true, num_args = 1..)]
    input: Vec<PathBuf>,
    /// Query poses per setting.
    #[arg(long, default_value_t = 400)]
    queries: usize,
    /// Seed of the random queries.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Hold out every Nth trial for the held-out setting.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(2..))]
    held_out_every: u64,
    /// Also evaluate a denser view set (80 views).
    #[arg(long)]
    dense_views: bool,
    /// Also sweep the refinement's settings, one at a time (17 more methods).
    #[arg(long)]
    refine_sweep: bool,
    /// Score only the methods whose label contains this text.
    #[arg(long, default_value = "")]
    only_methods: String,
    /// Largest relative change of a drawn bone's length (the protocol's 0.15); 0 draws every
    /// bone at its true length.
    #[arg(long, default_value_t = kamae_builder::eval::BONE_CHANGE)]
    bone_change: f32,
    /// Write the report here (atomically); without it, print it.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct BuildArgs {
    /// Folders to search (recursively) for trials.
    #[arg(long, required = true, num_args = 1..)]
    input: Vec<PathBuf>,
    /// The database file to write (atomically).
    #[arg(long)]
    output: PathBuf,
    /// Sample every Nth frame (frames 1, 1+N, 1+2N, ...).
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u32).range(1..))]
    stride: u32,
    /// The paper's greedy dedup: keep a feature only if its best score against the features
    /// kept so far is below this (1 to 90). Without it every sampled feature is kept.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=90))]
    dedup_threshold: Option<u32>,
    /// The view set: `paper` (24 views) or `grid:AZxEL1,EL2,...` (e.g. grid:8x0,30,-30).
    #[arg(long, default_value = "paper", value_parser = parse_view_set)]
    views: ViewSet,
    /// Trial descriptions, in the format of CMU's index.txt (`01_01<TAB>description`).
    #[arg(long)]
    index: Option<PathBuf>,
    /// Check the input files against a manifest in the format of MANIFEST.tsv.
    #[arg(long)]
    manifest: Option<PathBuf>,
    /// Fail on any broken or unusable trial and on manifest mismatches instead of skipping.
    #[arg(long)]
    strict: bool,
    /// Threads to use (default: one per core). The output is the same whatever the number.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    threads: Option<u32>,
    /// The database's title (default: made from the data).
    #[arg(long)]
    title: Option<String>,
    /// A file with the provenance text (default: CMU's when the input looks like CMU data).
    #[arg(long)]
    provenance_file: Option<PathBuf>,
    /// A file with the licence or usage terms (default: CMU's when the input looks like CMU).
    #[arg(long)]
    licence_file: Option<PathBuf>,
    /// A file with the attribution line (default: CMU's when the input looks like CMU).
    #[arg(long)]
    attribution_file: Option<PathBuf>,
    /// Frames a second of the AMC files, which do not store it (CMU captured at 120).
    #[arg(long, default_value_t = 120.0)]
    amc_fps: f32,
    /// BVH files: the joint map, a JSON file naming the BVH joint of each of the ten sites, the
    /// hips and the head (default: a built-in map chosen by the joint names; see the README).
    #[arg(long)]
    joint_map: Option<PathBuf>,
    /// BVH files: their length unit, `m`, `cm`, `in` or `cmu` (an inch / 0.45) (default:
    /// detected from the skeleton's height).
    #[arg(long, value_parser = parse_bvh_units)]
    bvh_units: Option<kamae_builder::bvh::Units>,
    /// BVH files: the up axis, `y` or `z` (default: detected from the rest pose).
    #[arg(long, value_parser = parse_bvh_up)]
    bvh_up: Option<kamae_builder::bvh::UpAxis>,
    /// BVH files: drop the first frame, `yes`, `no` or `auto` (when it is a T-pose: its root
    /// rotation exactly zero and a channel jumping by more than 20 degrees to the next frame).
    #[arg(long, default_value = "auto", value_parser = parse_skip_first_frame)]
    skip_first_frame: kamae_builder::bvh::SkipFirstFrame,
}

fn parse_bvh_units(text: &str) -> Result<kamae_builder::bvh::Units, String> {
    kamae_builder::bvh::Units::from_name(text)
        .ok_or_else(|| format!("`{text}` is not a unit: expected m, cm, in or cmu"))
}

fn parse_bvh_up(text: &str) -> Result<kamae_builder::bvh::UpAxis, String> {
    match text {
        "y" | "Y" => Ok(kamae_builder::bvh::UpAxis::Y),
        "z" | "Z" => Ok(kamae_builder::bvh::UpAxis::Z),
        _ => Err(format!("`{text}` is not an up axis: expected y or z")),
    }
}

fn parse_skip_first_frame(text: &str) -> Result<kamae_builder::bvh::SkipFirstFrame, String> {
    use kamae_builder::bvh::SkipFirstFrame;
    match text {
        "yes" => Ok(SkipFirstFrame::Yes),
        "no" => Ok(SkipFirstFrame::No),
        "auto" => Ok(SkipFirstFrame::Auto),
        _ => Err(format!("`{text}`: expected yes, no or auto")),
    }
}

fn parse_view(text: &str) -> Result<View, String> {
    inspect::parse_view(text)
}

fn parse_view_set(text: &str) -> Result<ViewSet, String> {
    build::parse_view_set(text)
}

fn read_text(path: &Option<PathBuf>, what: &str) -> Result<Option<String>> {
    path.as_ref()
        .map(|p| {
            std::fs::read_to_string(p)
                .map(|t| t.trim().to_owned())
                .with_context(|| format!("cannot read the {what} file {}", p.display()))
        })
        .transpose()
}

fn run_build(args: BuildArgs) -> Result<()> {
    let options = BuildOptions {
        inputs: args.input,
        stride: args.stride,
        dedup_threshold: args.dedup_threshold,
        views: args.views,
        index: args.index,
        manifest: args.manifest,
        strict: args.strict,
        texts: MetaTexts {
            title: args.title,
            provenance: read_text(&args.provenance_file, "provenance")?,
            licence: read_text(&args.licence_file, "licence")?,
            attribution: read_text(&args.attribution_file, "attribution")?,
        },
        progress: std::io::stderr().is_terminal(),
        amc_fps: args.amc_fps,
        bvh: kamae_builder::bvh::ImportOptions {
            units: args.bvh_units,
            up: args.bvh_up,
            skip_first_frame: args.skip_first_frame,
            joint_map: args
                .joint_map
                .as_deref()
                .map(kamae_builder::bvh::JointMap::read)
                .transpose()
                .context("cannot read the joint map")?,
        },
    };
    let output = args.output;
    let run = || build::build_to_file(&options, &output);
    let (report, removed) = match args.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n as usize)
            .build()
            .context("cannot start the worker threads")?
            .install(run),
        None => run(),
    }?;
    let size = std::fs::metadata(&output).map(|m| m.len()).unwrap_or(0);
    println!(
        "wrote {} ({} bytes, {:.2} MB)",
        output.display(),
        kamae_core::display::thousands(size),
        size as f64 / 1e6
    );
    if removed > 0 {
        println!("removed {removed} stale temporary files of an interrupted earlier run");
    }
    print!("{report}");
    Ok(())
}

fn run_bvh(args: BvhArgs) -> Result<()> {
    use kamae_builder::export::{self, BvhRequest};
    let (db, _) = load(&args.db)?;
    let request = match args.clip_seconds {
        Some(seconds) => BvhRequest::Clip {
            pose: args.pose,
            seconds,
        },
        None => BvhRequest::Pose(args.pose),
    };
    let bvh = export::export(&db, request)?;
    if let Some(path) = &args.joints_json {
        write_output(path, export::joints_json(&db, &bvh)?.as_bytes())?;
    }
    match &args.output {
        Some(path) => {
            write_output(path, bvh.text.as_bytes())?;
            eprintln!(
                "wrote {} ({} frames, {} s apart)",
                path.display(),
                bvh.joints.len(),
                bvh.frame_time_s
            );
        }
        None => {
            use std::io::Write;
            let mut stdout = std::io::stdout().lock();
            stdout
                .write_all(bvh.text.as_bytes())
                .and_then(|()| stdout.flush())
                .context("cannot write the BVH file to standard output")?;
        }
    }
    Ok(())
}

fn run_eval(args: EvalArgs) -> Result<()> {
    if !(0.0..1.0).contains(&args.bone_change) {
        anyhow::bail!(
            "--bone-change must be at least 0 and below 1, found {}",
            args.bone_change
        );
    }
    let (db, _) = load(&args.db)?;
    let config = kamae_builder::eval::EvalConfig {
        inputs: args.input.clone(),
        queries: args.queries,
        seed: args.seed,
        held_out_every: args.held_out_every as usize,
        dense_views: args.dense_views,
        refine_sweep: args.refine_sweep,
        only_methods: args.only_methods.clone(),
        bone_change: args.bone_change,
    };
    let log = |line: &str| eprintln!("eval: {line}");
    let rows = kamae_builder::eval::run(&db, &config, &log)?;
    let mut command = format!(
        "kamae-builder eval {} --input {} --queries {} --seed {} --held-out-every {}",
        args.db.display(),
        args.input
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" "),
        args.queries,
        args.seed,
        args.held_out_every
    );
    if args.dense_views {
        command.push_str(" --dense-views");
    }
    if args.refine_sweep {
        command.push_str(" --refine-sweep");
    }
    if args.bone_change != kamae_builder::eval::BONE_CHANGE {
        command.push_str(&format!(" --bone-change {}", args.bone_change));
    }
    if !args.only_methods.is_empty() {
        command.push_str(&format!(" --only-methods {:?}", args.only_methods));
    }
    let report = kamae_builder::eval::report(&rows, &config, &command);
    match &args.out {
        Some(out) => write_output(out, report.as_bytes())?,
        None => print!("{report}"),
    }
    Ok(())
}

/// Writes a report or picture atomically, after removing what an interrupted earlier write of
/// the same path left (as `build` does for its database).
fn write_output(out: &Path, bytes: &[u8]) -> Result<()> {
    let removed = kamae_core::fsutil::remove_stale_temp_files(out)
        .with_context(|| format!("cannot clean up old temporary files of {}", out.display()))?;
    if removed > 0 {
        eprintln!(
            "removed {removed} stale temporary file{} of {}",
            if removed == 1 { "" } else { "s" },
            out.display()
        );
    }
    kamae_core::fsutil::write_atomically(out, bytes)
        .with_context(|| format!("cannot write {}", out.display()))
}

fn load(file: &Path) -> Result<(Database, std::time::Duration)> {
    let started = Instant::now();
    let db = Database::load(file).context("cannot open the database")?;
    Ok((db, started.elapsed()))
}

/// True when the error is the reader of our standard output going away (`| head`): not a
/// failure of the command.
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            || cause
                .downcast_ref::<serde_json::Error>()
                .and_then(serde_json::Error::io_error_kind)
                == Some(std::io::ErrorKind::BrokenPipe)
    })
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, leaving out a cause whose text the previous message
/// already ends with (some errors print their source as part of their own message).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let message = cause.to_string();
        if text.ends_with(&message) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&message);
    }
    text
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Build(args) => run_build(args),
        Command::Eval(args) => run_eval(args),
        Command::Bvh(args) => run_bvh(args),
        Command::Info { file } => {
            let (db, took) = load(&file)?;
            let bytes = std::fs::metadata(&file)
                .with_context(|| format!("cannot inspect {}", file.display()))?
                .len();
            print!("{}", inspect::info_text(&db, &file, bytes, took));
            Ok(())
        }
        Command::Query { file } => {
            let (db, _) = load(&file)?;
            let stdin = std::io::stdin().lock();
            let stdout = std::io::stdout().lock();
            query::serve(&db, stdin, std::io::BufWriter::new(stdout))
                .context("cannot read the queries or write the answers")?;
            Ok(())
        }
        Command::Dump { file } => {
            let (db, _) = load(&file)?;
            let stdout = std::io::stdout().lock();
            inspect::dump(&db, std::io::BufWriter::new(stdout))
        }
        Command::Render {
            file,
            pose,
            view,
            size,
            out,
        } => {
            if !(1..=kamae_core::render::MAX_SIDE_PX).contains(&size) {
                bail!(
                    "--size must be from 1 to {} pixels, not {size}",
                    kamae_core::render::MAX_SIDE_PX
                );
            }
            let (db, _) = load(&file)?;
            let png = inspect::render_pose(&db, pose, &view, size)?;
            write_output(&out, &png)
        }
    }
}
