# Plain aliases of cargo and xtask commands.
.PHONY: test quickstart bench fmt lint data-stats

test:
	cargo test --workspace

quickstart:
	cargo xtask quickstart

bench:
	cargo xtask bench pcc-step --batch 64 --seq-len 16

fmt:
	cargo fmt --all

lint:
	cargo clippy --workspace --all-targets

data-stats:
	cargo xtask data-stats --alfred ../shared/alfred
