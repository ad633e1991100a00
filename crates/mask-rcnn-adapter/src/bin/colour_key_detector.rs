//! A minimal detector speaking hacr's masker protocol (see hacr-mask-rcnn-adapter's docs): each
//! `--key CLASS=R,G,B` makes the pixels of exactly that colour instances of CLASS, one per
//! 4-connected region, scored by size (area / (area + 1)). For tests and as a template for
//! wrapping a real detector.
//!
//! Usage: `hacr-colour-key-detector [--key CLASS=R,G,B]... [--exit-after N]`; with
//! `--exit-after N` it exits after answering N requests (a stand-in for a crash).

use std::io::{BufRead, Write};

use hacr_mask_rcnn_adapter::segmenter::connected_regions;
use hacr_mask_rcnn_adapter::{Reply, ReplyInstance, Request};
use hacr_types::Mask;

fn main() {
    let mut keys: Vec<(String, [u8; 3])> = Vec::new();
    let mut exit_after: Option<usize> = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let value = args
            .next()
            .unwrap_or_else(|| usage(&format!("{arg} needs a value")));
        match arg.as_str() {
            "--key" => keys.push(parse_key(&value)),
            "--exit-after" => {
                exit_after = Some(value.parse().unwrap_or_else(|_| usage("--exit-after N")));
            }
            _ => usage(&format!("unknown argument {arg}")),
        }
    }
    let stdin = std::io::stdin();
    let mut stdout = std::io::stdout().lock();
    for (answered, line) in stdin.lock().lines().enumerate() {
        if exit_after == Some(answered) {
            std::process::exit(3);
        }
        let Ok(line) = line else { return };
        let reply = match serde_json::from_str::<Request>(&line) {
            Err(e) => Reply {
                id: 0,
                instances: None,
                error: Some(format!("bad request: {e}")),
            },
            Ok(request) => answer(&request, &keys),
        };
        let text = serde_json::to_string(&reply).expect("a reply serialises");
        if writeln!(stdout, "{text}")
            .and_then(|()| stdout.flush())
            .is_err()
        {
            return;
        }
    }
}

fn usage(problem: &str) -> ! {
    eprintln!("hacr-colour-key-detector: {problem}");
    eprintln!("usage: hacr-colour-key-detector [--key CLASS=R,G,B]... [--exit-after N]");
    std::process::exit(2)
}

fn parse_key(value: &str) -> (String, [u8; 3]) {
    let bad = || -> ! { usage(&format!("--key {value}: expected CLASS=R,G,B")) };
    let Some((class, rgb)) = value.split_once('=') else {
        bad()
    };
    let parts: Vec<u8> = rgb
        .split(',')
        .map(|p| p.trim().parse::<u8>().unwrap_or_else(|_| bad()))
        .collect();
    let [r, g, b] = parts[..] else { bad() };
    (class.to_string(), [r, g, b])
}

fn answer(request: &Request, keys: &[(String, [u8; 3])]) -> Reply {
    let frame = match request.frame() {
        Ok(f) => f,
        Err(e) => {
            return Reply {
                id: request.id,
                instances: None,
                error: Some(e),
            }
        }
    };
    let mut instances = Vec::new();
    for (class, colour) in keys.iter().filter(|(c, _)| *c == request.class) {
        let size = frame.size;
        let keyed: Vec<bool> = frame.pixels.iter().map(|p| p == colour).collect();
        for region in connected_regions(&keyed, size) {
            let mut mask = Mask::empty(size);
            for i in region {
                mask.set(i / size, i % size, true);
            }
            let area = mask.area() as f32;
            instances.push(ReplyInstance {
                class: class.clone(),
                score: area / (area + 1.0),
                runs: mask.to_runs(),
            });
        }
    }
    Reply {
        id: request.id,
        instances: Some(instances),
        error: None,
    }
}
