"""One paper-sized master training step in PyTorch, for comparison with
`cargo xtask bench master-step`.

The same network as hacr's MasterStepBench (hacr-model.md section 6): word embedding
2000x100, BiLSTM 100 -> 512 per direction (packed), attention pooling Linear(1024 -> 1);
h_0 = tanh(Linear(1024 -> 1024)(pooled first subtask)); per step, attention over the current
subtask's tokens with key/query Linear(1024 -> 128) + ReLU, three dynamic filters
Linear(1024 -> 3 x 64), tanh and L2-normalised, applied to each of five 64 x 49 views (735
responses), the object class embedding 119x100 -> Linear(100 -> 512), the previous action's
embedding 8x100, LSTMCell(2371 -> 1024) with dropout 0.3 on the features and on h and c, the
6-way head and two sigmoid monitors on [h; input] (3395); cross-entropy + 0.2 / 0.3 MSE; Adam.
Batch 16 of 40 steps, two subtasks of 20 tokens each (the switch half-way).

    python3 -m venv /tmp/torch && /tmp/torch/bin/pip install torch numpy
    /tmp/torch/bin/python bench/pytorch_master_step.py --threads 2 --steps 10
"""

import argparse
import json
import statistics
import time

import torch
from torch import nn
import torch.nn.functional as F


class Master(nn.Module):
    def __init__(self, vocab=2000, emb=100, hidden=512, att=128, filters=3, channels=64,
                 views=5, cells=49, obj=100, obj_proj=512, act=100, cell=1024, actions=6):
        super().__init__()
        lang = 2 * hidden
        self.filters, self.channels = filters, channels
        self.emb = nn.Embedding(vocab, emb, padding_idx=0)
        self.lstm = nn.LSTM(emb, hidden, batch_first=True, bidirectional=True)
        self.pool = nn.Linear(lang, 1)
        self.init = nn.Linear(lang, cell)
        self.key = nn.Linear(lang, att)
        self.query = nn.Linear(cell, att)
        self.filt = nn.Linear(lang, filters * channels)
        self.obj_emb = nn.Embedding(119, obj)
        self.obj_proj = nn.Linear(obj, obj_proj)
        self.prev = nn.Embedding(8, act)
        inp = filters * cells * views + lang + act + obj_proj
        self.cell = nn.LSTMCell(inp, cell)
        self.head = nn.Linear(cell + inp, actions)
        self.sub = nn.Linear(cell + inp, 1)
        self.prog = nn.Linear(cell + inp, 1)

    def encode(self, ids, lengths):
        x = self.emb(ids)
        packed = nn.utils.rnn.pack_padded_sequence(x, lengths, batch_first=True, enforce_sorted=False)
        h, _ = self.lstm(packed)
        h, _ = nn.utils.rnn.pad_packed_sequence(h, batch_first=True, total_length=ids.shape[1])
        mask = torch.arange(ids.shape[1])[None, :] < lengths[:, None]
        scores = self.pool(h).squeeze(-1).masked_fill(~mask, float("-inf"))
        pooled = (torch.softmax(scores, -1).unsqueeze(-1) * h).sum(1)
        return h, mask, pooled

    def forward(self, ids, lengths, objects, first, subtask, views, previous):
        tokens, mask, pooled = self.encode(ids, lengths)
        keys = F.relu(self.key(tokens))
        objs = self.obj_proj(self.obj_emb(objects))
        h = torch.tanh(self.init(pooled[first]))
        c = torch.zeros_like(h)
        b, t = previous.shape
        outs = []
        for s in range(t):
            rows = subtask[:, s]
            v = F.dropout(views[:, s], 0.3, True)  # (B, V, C, K)
            q = F.relu(self.query(h))
            sc = (keys[rows] @ q.unsqueeze(2)).squeeze(2) / keys.shape[-1] ** 0.5
            sc = sc.masked_fill(~mask[rows], float("-inf"))
            attended = (torch.softmax(sc, -1).unsqueeze(1) @ tokens[rows]).squeeze(1)
            bank = torch.tanh(self.filt(attended)).view(b, self.filters, self.channels)
            bank = bank / bank.norm(dim=2, keepdim=True)
            vv = v.transpose(1, 2).reshape(b, self.channels, -1)
            grounded = (bank @ vv / self.channels ** 0.5).reshape(b, -1)
            x = torch.cat([grounded, attended, self.prev(previous[:, s]), objs[rows]], 1)
            h, c = self.cell(x, (h, c))
            h, c = F.dropout(h, 0.3, True), F.dropout(c, 0.3, True)
            head = torch.cat([h, x], 1)
            outs.append((self.head(head), torch.sigmoid(self.sub(head)).squeeze(1),
                         torch.sigmoid(self.prog(head)).squeeze(1)))
        return outs


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    b, t, tokens = 16, 40, 20
    model = Master()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    ids = torch.randint(2, 2000, (2 * b, tokens))
    lengths = torch.full((2 * b,), tokens)
    objects = torch.randint(1, 119, (2 * b,))
    first = torch.arange(b) * 2
    subtask = first[:, None] + (torch.arange(t)[None, :] >= t // 2).long()
    views = torch.randn(b, t, 5, 64, 49)
    labels = torch.randint(0, 5, (b, t))
    labels[:, t // 2 - 1] = 5
    labels[:, t - 1] = 5
    previous = torch.cat([torch.full((b, 1), 7), labels[:, :-1]], 1)
    y_sub = torch.rand(b, t)
    y_prog = (torch.arange(t) + 1).float().div(t).expand(b, t)

    def step():
        opt.zero_grad()
        outs = model(ids, lengths, objects, first, subtask, views, previous)
        logits = torch.stack([o[0] for o in outs], 1)
        sub = torch.stack([o[1] for o in outs], 1)
        prog = torch.stack([o[2] for o in outs], 1)
        loss = F.cross_entropy(logits.reshape(-1, 6), labels.reshape(-1)) \
            + 0.2 * F.mse_loss(sub, y_sub) + 0.3 * F.mse_loss(prog, y_prog)
        loss.backward()
        opt.step()
        return loss.item()

    for _ in range(a.warmup):
        step()
    times = []
    for _ in range(a.steps):
        t0 = time.perf_counter()
        step()
        times.append((time.perf_counter() - t0) * 1000)
    times.sort()
    median = statistics.median(times)
    params = sum(p.numel() for p in model.parameters())
    print(f"pytorch {torch.__version__}, {a.threads} threads, {params} parameters: "
          f"median {median:.1f} ms (min {times[0]:.1f}, max {times[-1]:.1f}) over {a.steps} steps")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"bench": "master-step", "framework": "pytorch", "median_ms": median,
                       "times_ms": times, "parameters": params, "threads": a.threads}, f)


if __name__ == "__main__":
    main()
