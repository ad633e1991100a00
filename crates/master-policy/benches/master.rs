//! One training step of the master (batch 16, 40 navigation steps, two subtasks of 20 tokens,
//! five views of the compact encoder's 64 x 49 features, Adam): small sizes with both cell
//! kernels, and the paper's sizes with the fused cell. Then one navigation episode at inference
//! (batch 1, the same shapes, the paper's sizes, the fused cell): on the network over the
//! `VarMap`, which records a backward graph, on the same weights detached, and through
//! [`LearnedNavigator`].

use candle_core::{Device, Tensor};
use criterion::{criterion_group, criterion_main, Criterion};
use hacr_language::{TokenBatch, Vocab};
use hacr_master_policy::{
    CellKernel, LearnedNavigator, MasterStepBench, MasterStepShape, NavAction, NavConfig, NavModel,
    NavNet, NavPreset, NavSizes, Navigator, NAV_START_INDEX,
};
use hacr_types::{ObjectClass, SeededRng};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("master-step");
    group.sample_size(10);
    let cases = [
        ("small-fused", NavSizes::SMALL, CellKernel::Fused),
        ("small-composed", NavSizes::SMALL, CellKernel::Composed),
        ("paper-fused", NavSizes::PAPER, CellKernel::Fused),
    ];
    for (name, sizes, kernel) in cases {
        let mut step = MasterStepBench::new(sizes, kernel, MasterStepShape::default()).unwrap();
        group.bench_function(name, |b| b.iter(|| step.step().unwrap()));
    }
    group.finish();
}

/// An episode at inference: two subtask texts, their objects, and each step's five views.
struct Episode {
    texts: Vec<String>,
    objects: Vec<ObjectClass>,
    /// Per step, (5, channels, cells) features.
    views: Vec<Tensor>,
}

impl Episode {
    /// A seeded episode of `shape` (its batch unused) over `words`.
    fn new(shape: MasterStepShape, words: &[String]) -> Episode {
        let mut rng = SeededRng::new(11);
        let mut text = || -> String {
            (0..shape.tokens)
                .map(|_| words[rng.below(words.len())].as_str())
                .collect::<Vec<_>>()
                .join(" ")
        };
        let texts = vec![text(), text()];
        let cells = hacr_vision::CELLS;
        let views = (0..shape.steps)
            .map(|_| {
                let values: Vec<f32> = (0..5 * shape.channels * cells)
                    .map(|_| rng.normal() as f32)
                    .collect();
                Tensor::from_vec(values, (5, shape.channels, cells), &Device::Cpu).unwrap()
            })
            .collect();
        let objects = vec![ObjectClass::from_index(5).unwrap(); 2];
        Episode {
            texts,
            objects,
            views,
        }
    }
}

/// The episode through `net` as [`LearnedNavigator`] runs it: the texts encoded, then one step
/// per views, the best action fed back, the second subtask read from half-way.
fn drive(net: &NavNet, vocab: &Vocab, episode: &Episode) -> usize {
    let u32s = |v: &[u32]| Tensor::from_vec(v.to_vec(), v.len(), &Device::Cpu).unwrap();
    let ids: Vec<Vec<u32>> = episode.texts.iter().map(|t| vocab.encode(t)).collect();
    let refs: Vec<&[u32]> = ids.iter().map(Vec::as_slice).collect();
    let tokens = TokenBatch::new(&refs, 0, &Device::Cpu).unwrap();
    let objects: Vec<u32> = episode.objects.iter().map(|o| o.index() as u32).collect();
    let mut state = net.start(&tokens, &u32s(&objects), &u32s(&[0])).unwrap();
    let (mut previous, mut manipulates) = (NAV_START_INDEX, 0);
    for (i, views) in episode.views.iter().enumerate() {
        let subtask = u32::from(2 * i >= episode.views.len());
        let out = net
            .step(
                &mut state,
                &u32s(&[subtask]),
                &views.unsqueeze(0).unwrap(),
                &u32s(&[previous as u32]),
                None,
            )
            .unwrap();
        let scores: Vec<f32> = out.action.squeeze(0).unwrap().to_vec1().unwrap();
        previous = (0..scores.len())
            .filter(|&a| a != NavAction::Stop.index())
            .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
            .unwrap();
        manipulates += usize::from(previous == NavAction::Manipulate.index());
    }
    manipulates
}

/// The episode through a fresh [`LearnedNavigator`], as the orchestrator makes one per episode.
fn navigate(model: &NavModel, episode: &Episode) -> usize {
    let mut navigator = LearnedNavigator::new(model.clone());
    navigator.reset(&episode.texts, &episode.objects).unwrap();
    let mut manipulates = 0;
    for (i, views) in episode.views.iter().enumerate() {
        if 2 * i == episode.views.len() {
            navigator.next_subtask();
        }
        let decision = navigator.act(views).unwrap();
        navigator.executed(decision.action);
        manipulates += usize::from(decision.action == NavAction::Manipulate);
    }
    manipulates
}

fn inference(c: &mut Criterion) {
    let words: Vec<String> = (0..1998).map(|i| format!("w{i}")).collect();
    let vocab = Vocab::build(words.iter().map(String::as_str), 1);
    let shape = MasterStepShape::default();
    let config = NavConfig::new(
        NavPreset::Paper,
        NavSizes::PAPER,
        vocab.len(),
        shape.channels,
    );
    let model = NavModel::untrained(&config, vocab, 1).unwrap();
    let detached = NavNet::detached(model.config(), &model.varmap).unwrap();
    let episode = Episode::new(shape, &words);
    let mut group = c.benchmark_group("master-inference");
    group.sample_size(20);
    group.bench_function("varmap", |b| {
        b.iter(|| drive(&model.net, &model.vocab, &episode))
    });
    group.bench_function("detached", |b| {
        b.iter(|| drive(&detached, &model.vocab, &episode))
    });
    group.bench_function("navigator", |b| b.iter(|| navigate(&model, &episode)));
    group.finish();
}

criterion_group!(benches, bench, inference);
criterion_main!(benches);
