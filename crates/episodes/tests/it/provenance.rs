//! What a component was trained on: the record in its manifest, the episodes it covers, and
//! the trajectories left for held-out scoring.

use std::collections::BTreeMap;
use std::path::Path;

use hacr_episodes::{
    held_out_pool, region_trajectories, spread_over, unseen_of, EpisodeError, InitialisedFrom,
    Source, TrainedOn,
};
use hacr_nn::checkpoint::write_json;
use hacr_types::Manifest;
use serde_json::{json, Value};

use crate::replica_source;

/// Writes a manifest of `component` with `data` as its training data into `dir`.
fn write_manifest(dir: &Path, component: &str, data: BTreeMap<String, Value>) {
    std::fs::create_dir_all(dir).unwrap();
    let manifest = Manifest::new(component, String::new(), data, BTreeMap::new());
    write_json(&dir.join("manifest.json"), &manifest).unwrap();
}

fn record(source: &str, episodes: usize, from: Option<TrainedOn>) -> TrainedOn {
    TrainedOn {
        source: source.into(),
        episodes,
        initialised_from: from.map(|earlier| InitialisedFrom {
            path: format!("runs/{}", earlier.episodes).into(),
            training_data: Box::new(earlier),
        }),
    }
}

#[test]
fn a_record_round_trips_through_a_manifest_with_its_extra_fields() {
    let dir = tempfile::tempdir().unwrap();
    let chain = record(
        "trajectories of train",
        5,
        Some(record("trajectories of train", 3, None)),
    );
    let data = chain.training_data([("frames", json!(120)), ("threads", json!(2))]);
    assert_eq!(data["frames"], json!(120));
    assert_eq!(data["episodes"], json!(5));
    assert_eq!(data["source"], json!("trajectories of train"));
    assert_eq!(
        data["initialised_from"]["training_data"]["episodes"],
        json!(3)
    );
    write_manifest(dir.path(), "masker", data);
    assert_eq!(TrainedOn::read(dir.path(), "masker").unwrap(), chain);
}

#[test]
fn a_record_without_a_start_writes_no_initialised_from() {
    let plain = record("procedural episodes of series 1", 4, None);
    let data = plain.training_data([]);
    assert!(!data.contains_key("initialised_from"), "{data:?}");
    let dir = tempfile::tempdir().unwrap();
    write_manifest(dir.path(), "encoder", data);
    assert_eq!(TrainedOn::read(dir.path(), "encoder").unwrap(), plain);
}

#[test]
fn a_manifest_without_episodes_names_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let data = BTreeMap::from([("source".to_string(), json!("trajectories of train"))]);
    write_manifest(dir.path(), "masker", data);
    match TrainedOn::read(dir.path(), "masker") {
        Err(EpisodeError::Provenance { path, message }) => {
            assert_eq!(path, dir.path().join("manifest.json"));
            assert!(message.contains("episodes"), "{message}");
        }
        other => panic!("expected a provenance error, got {other:?}"),
    }
}

#[test]
fn a_manifest_of_another_component_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    write_manifest(
        dir.path(),
        "encoder",
        record("x", 1, None).training_data([]),
    );
    assert!(matches!(
        TrainedOn::read(dir.path(), "masker"),
        Err(EpisodeError::Checkpoint(_))
    ));
}

#[test]
fn episodes_of_a_replica_source_unite_the_chain_and_ignore_other_sources() {
    let source = replica_source("train");
    let all: Vec<usize> = (0..source.count().unwrap()).collect();
    // Trained on 2 of train, started from a run on 3 of train, itself started from a run on
    // valid_seen.
    let chain = record(
        "trajectories of train",
        2,
        Some(record(
            "trajectories of train",
            3,
            Some(record("trajectories of valid_seen", 1, None)),
        )),
    );
    let mut expected: Vec<usize> = spread_over(&all, 2)
        .into_iter()
        .chain(spread_over(&all, 3))
        .collect();
    expected.sort_unstable();
    expected.dedup();
    let covered = chain.episodes_of(&source).unwrap();
    assert_eq!(covered, expected);
    assert!(covered.len() > 3, "{covered:?}");
    // Only the valid_seen record matches the valid_seen source.
    let valid = replica_source("valid_seen");
    assert_eq!(chain.episodes_of(&valid).unwrap(), valid.spread(1).unwrap());
    // A record of another source covers nothing here, and a procedural source has none.
    let other = record("trajectories of valid_seen", 4, None);
    assert!(other.episodes_of(&source).unwrap().is_empty());
    let procedural = record("procedural episodes of series 1", 4, None);
    assert!(procedural
        .episodes_of(&Source::procedural(1))
        .unwrap()
        .is_empty());
}

#[test]
fn the_held_out_pool_is_what_neither_the_segmenter_nor_the_regions_used() {
    let seen: Vec<usize> = (0..40).filter(|k| k % 3 == 0).collect();
    let unseen = unseen_of(40, &seen);
    assert_eq!(unseen.len(), 26);
    assert!(unseen.iter().all(|k| k % 3 != 0));
    // The region classifier takes 7 spread over the 26 the segmenter did not see.
    let region = region_trajectories(40, &seen, 7);
    assert_eq!(region, [1, 5, 11, 17, 22, 28, 34]);
    let pool = held_out_pool(40, &seen, Some(7));
    let expected: Vec<usize> = (0..40)
        .filter(|k| !seen.contains(k) && !region.contains(k))
        .collect();
    assert_eq!(pool, expected);
    assert_eq!(pool.len(), 40 - 14 - 7);
    // Without a region classifier, only the segmenter's are left out.
    assert_eq!(held_out_pool(40, &seen, None), unseen);
    // A region classifier on all the rest leaves nothing.
    assert!(held_out_pool(40, &seen, Some(0)).is_empty());
}
