//! `quickstart` and `gen-fixtures`: the no-download path through what is built so far.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context;
use hacr_alfred::{AlfredRoot, LoadOptions, SyntheticConfig};
use hacr_language::TrainOutcome;
use hacr_master_policy::{evaluate_oem, train_oem, Oem, OemConfig};
use hacr_pcc::{evaluate_pcc, train_pcc, Pcc, PccConfig};
use serde_json::json;

use crate::common::{pct, print_table, set_threads, write_json};

/// Arguments of `quickstart`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run folder for the checkpoints.
    #[arg(long, default_value = "runs/quickstart")]
    out: PathBuf,
    /// Training epochs of each component.
    #[arg(long, default_value_t = 3)]
    epochs: usize,
    /// Seed of data generation and training.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Also write the results as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// Arguments of `gen-fixtures`.
#[derive(Debug, clap::Args)]
pub struct GenArgs {
    /// Folder to write the ALFRED root into.
    #[arg(long)]
    out: PathBuf,
    /// Training trajectories.
    #[arg(long, default_value_t = 600)]
    train: usize,
    /// valid_seen trajectories.
    #[arg(long, default_value_t = 80)]
    valid: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 7)]
    seed: u64,
}

/// Runs `gen-fixtures`.
pub fn generate(args: GenArgs) -> anyhow::Result<()> {
    let config = SyntheticConfig {
        splits: vec![
            ("train".into(), args.train),
            ("valid_seen".into(), args.valid),
        ],
        annotations: 3,
        seed: args.seed,
    };
    let trajectories = hacr_alfred::generate_synthetic(&config);
    hacr_alfred::write_synthetic_root(&args.out, &trajectories)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!(
        "wrote {} synthetic trajectories under {}",
        trajectories.len(),
        args.out.display()
    );
    Ok(())
}

/// Runs `quickstart`.
pub fn run(args: Args) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    println!("hacr quickstart: embedded synthetic data (template language written for hacr), no download.");
    println!("Built so far: data reader, PCC, OEM, loop escape, simulator with ALFRED replicas, vision, masker, expert episodes. The interaction policies and the orchestrator come later.\n");
    let tmp = tempfile::tempdir()?;
    let config = SyntheticConfig {
        seed: args.seed,
        ..SyntheticConfig::default()
    };
    hacr_alfred::write_synthetic_root(tmp.path(), &hacr_alfred::generate_synthetic(&config))?;
    let root = AlfredRoot::open(tmp.path())?;
    let strict = LoadOptions { strict: true };
    let train = root.load_split("train", strict)?.trajectories;
    let valid = root.load_split("valid_seen", strict)?.trajectories;
    let (out, epochs) = (&args.out, args.epochs);
    let data = || BTreeMap::from([("root".to_string(), json!("embedded synthetic set"))]);
    let mut pcc_config = PccConfig::fast();
    (pcc_config.train.epochs, pcc_config.train.seed) = (epochs, args.seed);
    let mut oem_config = OemConfig::fast();
    (oem_config.train.epochs, oem_config.train.seed) = (epochs, args.seed);
    eprintln!("training the PCC ({epochs} epochs)...");
    let pcc_train = train_pcc(&train, &pcc_config, out, false, data(), &mut |_| {})?;
    eprintln!("training the OEM ({epochs} epochs)...");
    let oem_train = train_oem(&train, &oem_config, out, false, data(), &mut |_| {})?;
    let pcc = evaluate_pcc(&Pcc::load(out)?, "valid_seen", &valid)?;
    let oem = evaluate_oem(&Oem::load(out)?, "valid_seen", &valid)?;
    let seconds = |o: &TrainOutcome| format!("{:.1}", o.wall_seconds);
    let pcc_cells = [
        pcc.count.to_string(),
        pct(pcc.accuracy),
        pct(pcc.exact_plan_accuracy),
    ];
    let oem_cells = [oem.count.to_string(), pct(oem.accuracy), "-".into()];
    let rows = [
        [vec!["pcc".into(), seconds(&pcc_train)], pcc_cells.to_vec()].concat(),
        [vec!["oem".into(), seconds(&oem_train)], oem_cells.to_vec()].concat(),
    ];
    let header = [
        "component",
        "train s",
        "valid_seen count",
        "accuracy",
        "exact plans",
    ];
    print_table(&header, &rows);
    crate::plot::report(&out.join(hacr_pcc::COMPONENT));
    crate::plot::report(&out.join(hacr_master_policy::COMPONENT));
    let shown = out.display();
    println!(
        "\ncheckpoints in {shown} (try: cargo xtask eval-pcc --split valid_seen --run {shown})"
    );
    if let Some(path) = &args.json {
        let report =
            json!({"pcc": pcc, "oem": oem, "pcc_train": pcc_train, "oem_train": oem_train});
        write_json(path, &report)?;
    }
    Ok(())
}
