"""One paper-sized PCC training step in PyTorch, for comparison with `cargo xtask bench pcc-step`.

The same network as hacr's StepBench: embedding 2400x100, BiLSTM 100 -> 512 per direction
(packed sequences), attention pooling Linear(1024 -> 1), head 1024 -> 256 -> 8 with ReLU,
cross-entropy, Adam 1e-3; batch 64 of 16 random tokens. Prints the median of N steps in ms.

    pip install torch numpy
    python3 bench/pytorch_pcc_step.py --threads 2 --steps 20
"""

import argparse
import json
import statistics
import time

import torch
from torch import nn


class Pcc(nn.Module):
    def __init__(self, vocab=2400, emb=100, hidden=512, classes=8):
        super().__init__()
        self.emb = nn.Embedding(vocab, emb, padding_idx=0)
        self.lstm = nn.LSTM(emb, hidden, batch_first=True, bidirectional=True)
        self.att = nn.Linear(2 * hidden, 1)
        self.head = nn.Sequential(nn.Linear(2 * hidden, 256), nn.ReLU(), nn.Linear(256, classes))

    def forward(self, ids, lengths):
        x = self.emb(ids)
        packed = nn.utils.rnn.pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
        h, _ = self.lstm(packed)
        h, _ = nn.utils.rnn.pad_packed_sequence(h, batch_first=True, total_length=ids.shape[1])
        scores = self.att(h).squeeze(-1)
        mask = torch.arange(ids.shape[1])[None, :] < lengths[:, None]
        scores = scores.masked_fill(~mask, float("-inf"))
        alpha = torch.softmax(scores, dim=-1)
        pooled = (alpha.unsqueeze(-1) * h).sum(1)
        return self.head(pooled)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--seq-len", type=int, default=16)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    model = Pcc()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    ids = torch.randint(2, 2400, (a.batch, a.seq_len))
    lengths = torch.full((a.batch,), a.seq_len, dtype=torch.long)
    labels = torch.randint(0, 8, (a.batch,))
    times = []
    for i in range(a.steps + 3):
        t0 = time.perf_counter()
        opt.zero_grad()
        loss = nn.functional.cross_entropy(model(ids, lengths), labels)
        loss.backward()
        opt.step()
        if i >= 3:
            times.append((time.perf_counter() - t0) * 1000)
    result = {"median_ms": statistics.median(times), "torch": torch.__version__, "threads": a.threads,
              "batch": a.batch, "seq_len": a.seq_len}
    print(json.dumps(result))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f)


if __name__ == "__main__":
    main()
