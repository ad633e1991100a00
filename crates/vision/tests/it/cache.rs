//! The feature cache: shards, resuming, refusing another configuration, reading back; and the
//! panoramic view order.

use candle_core::{DType, Device, Tensor};
use hacr_vision::{entry_name, CacheConfig, CacheDtype, CacheWriter, FeatureCache};

fn config() -> CacheConfig {
    CacheConfig {
        split: "train".into(),
        shard_trajectories: 2,
        encoder: "runs/enc/encoder 0123".into(),
        channels: 4,
        grid: 7,
        shuffled_copies: 1,
        shuffle_seed: 5,
        views: CacheConfig::view_order(),
        dtype: CacheDtype::F16,
    }
}

fn stack(states: usize, offset: f32) -> Tensor {
    let n = states * 5 * 4 * 49;
    let data: Vec<f32> = (0..n).map(|i| offset + (i % 97) as f32 * 0.125).collect();
    Tensor::from_vec(data, (states, 5, 4, 7, 7), &Device::Cpu).unwrap()
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1().unwrap()
}

#[test]
fn shards_resume_and_read_back_as_written() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = CacheWriter::open(dir.path(), config()).unwrap();
    assert!(!w.shard_done(0));
    let bytes = w
        .write_shard(
            0,
            vec![
                (entry_name("a/trial_1", 0), stack(3, 0.0)),
                (entry_name("a/trial_1", 1), stack(3, 1.0)),
                (entry_name("b/trial_2", 0), stack(2, 2.0)),
                (entry_name("b/trial_2", 1), stack(2, 3.0)),
            ],
        )
        .unwrap();
    // f16 storage: two bytes per value, plus the header.
    assert!(
        bytes > (10 * 5 * 4 * 49 * 2) as u64 && bytes < (10 * 5 * 4 * 49 * 3) as u64,
        "{bytes}"
    );
    // A crash while writing shard 1 leaves only a temporary file, which does not count.
    std::fs::write(dir.path().join("shard-00001.safetensors.tmp"), b"partial").unwrap();
    drop(w);

    let mut w = CacheWriter::open(dir.path(), config()).unwrap();
    assert!(w.shard_done(0) && !w.shard_done(1));
    w.write_shard(
        1,
        vec![
            (entry_name("c/trial_3", 0), stack(4, 4.0)),
            (entry_name("c/trial_3", 1), stack(4, 5.0)),
        ],
    )
    .unwrap();
    assert_eq!(w.bytes(), FeatureCache::open(dir.path()).unwrap().bytes());
    assert_eq!(w.states(), 3 + 2 + 4);

    let cache = FeatureCache::open(dir.path()).unwrap();
    assert_eq!(
        cache.keys().collect::<Vec<_>>(),
        ["a/trial_1", "b/trial_2", "c/trial_3"]
    );
    assert_eq!(cache.states("c/trial_3"), Some(4));
    let back = cache.load("b/trial_2", 1).unwrap();
    assert_eq!(back.dims(), &[2, 5, 4, 7, 7]);
    assert_eq!(back.dtype(), DType::F32);
    // Multiples of 1/8 below 16 are exact in f16.
    assert_eq!(values(&back), values(&stack(2, 3.0)));
    let err = cache.load("d/trial_4", 0).unwrap_err().to_string();
    assert!(
        err.contains("d/trial_4") && err.contains("not in the cache"),
        "{err}"
    );
}

#[test]
fn another_configuration_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    CacheWriter::open(dir.path(), config()).unwrap();
    let other = CacheConfig {
        shuffled_copies: 2,
        ..config()
    };
    let err = CacheWriter::open(dir.path(), other)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("shuffled_copies") && err.contains("config.json"),
        "{err}"
    );
}

#[test]
fn a_stack_of_the_wrong_shape_names_the_entry() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = CacheWriter::open(dir.path(), config()).unwrap();
    let wrong = Tensor::zeros((2, 5, 8, 7, 7), DType::F32, &Device::Cpu).unwrap();
    let err = w
        .write_shard(0, vec![(entry_name("a/trial_1", 0), wrong)])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("a/trial_1#0") && err.contains("[2, 5, 8, 7, 7]"),
        "{err}"
    );
    assert!(!w.shard_done(0));
}

#[test]
fn panoramas_are_stored_in_the_one_view_order_and_a_cache_of_another_is_refused() {
    assert_eq!(
        CacheConfig::view_order(),
        ["ego", "left", "right", "up", "down"]
    );
    let dir = tempfile::tempdir().unwrap();
    CacheWriter::open(dir.path(), config()).unwrap();
    // A cache written in the order of the first caches (left, up, front, down, right).
    let older = CacheConfig {
        views: ["left", "up", "front", "down", "right"]
            .map(String::from)
            .to_vec(),
        ..config()
    };
    let err = CacheWriter::open(dir.path(), older)
        .unwrap_err()
        .to_string();
    assert!(err.contains("views"), "{err}");
}

#[test]
fn a_folder_without_config_is_not_a_cache() {
    let dir = tempfile::tempdir().unwrap();
    let err = FeatureCache::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("not a feature cache"), "{err}");
}

#[test]
fn a_u8_cache_reads_back_within_half_a_step_at_a_quarter_of_the_f32_size() {
    let dir = tempfile::tempdir().unwrap();
    let config = CacheConfig {
        dtype: CacheDtype::U8,
        shuffled_copies: 0,
        ..config()
    };
    let mut writer = CacheWriter::open(dir.path(), config).unwrap();
    let original = stack(3, 0.5);
    let bytes = writer
        .write_shard(0, vec![(entry_name("t0", 0), original.clone())])
        .unwrap();
    // One byte a value and a small header (the names, the shapes, the step).
    assert!(bytes < 3 * 5 * 4 * 49 + 1024, "{bytes}");
    let cache = FeatureCache::open(dir.path()).unwrap();
    let back = values(&cache.load("t0", 0).unwrap());
    let values = values(&original);
    let max = values.iter().cloned().fold(0f32, f32::max);
    for (a, b) in values.iter().zip(&back) {
        assert!((a - b).abs() <= max / 510.0 + 1e-6, "{a} read back as {b}");
    }
}
