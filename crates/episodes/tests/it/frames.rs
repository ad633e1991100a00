//! The frames path: views rendered at the encoder's side give the input the 300x300 frames
//! give, and the benchmark times both paths.

use hacr_episodes::frames::{bench_frames, encoder_views, FramesBenchConfig};
use hacr_episodes::{Silent, Source};
use hacr_types::{View, FRAME_SIZE};
use hacr_vision::{
    encoder_pixels, Backbone, ChannelShuffle, EncoderConfig, Sampling, VisualEncoder,
};

#[test]
fn views_rendered_at_the_encoder_s_side_are_the_centres_of_the_300_frames() {
    let source = Source::procedural(3);
    let encoder = Backbone::Compact(VisualEncoder::untrained(EncoderConfig::default(), 1).unwrap());
    let (mut same, mut total) = (0usize, 0usize);
    source
        .walk(0, |state| {
            if state.step % 4 != 0 {
                return Ok::<(), std::convert::Infallible>(());
            }
            let small = encoder_views(state.world, &encoder);
            for view in View::ALL {
                let big = state.rgb_view(view, FRAME_SIZE);
                let a = encoder_pixels(&big, ChannelShuffle::IDENTITY, Sampling::Point).unwrap();
                let b = encoder_pixels(small.get(view), ChannelShuffle::IDENTITY, Sampling::Point)
                    .unwrap();
                assert_eq!(small.get(view).size, 100);
                same += a.iter().zip(&b).filter(|(x, y)| x == y).count();
                total += a.len();
            }
            Ok(())
        })
        .unwrap();
    // The same ray through each pixel's centre: only edge pixels may round the other way.
    assert!(total > 0);
    assert!(same as f64 >= 0.995 * total as f64, "{same} of {total}");
}

#[test]
fn the_frames_benchmark_times_both_paths_on_the_same_states() {
    let source = Source::procedural(3);
    let config = FramesBenchConfig {
        states: 12,
        every: 2,
        batch: 10,
        repeats: 1,
    };
    let bench = bench_frames(&source, &[0, 1, 2, 3, 4], config, &Silent).unwrap();
    assert_eq!(bench.states, 12);
    assert_eq!(bench.frames, 60);
    assert_eq!((bench.path.side, bench.baseline.side), (100, 300));
    for t in [bench.path, bench.baseline] {
        assert!(t.render_fps > 0.0 && t.encode_fps > 0.0 && t.frames_fps > 0.0);
    }
    let json = bench.to_json();
    for key in [
        "render_fps",
        "encode_fps",
        "frames_fps",
        "baseline_frames_fps",
        "ratio",
    ] {
        assert!(json[key].as_f64().unwrap() > 0.0, "{key}");
    }
}
