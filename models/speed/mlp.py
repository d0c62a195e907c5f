"""The small network both speed models use: standardise, two tanh layers, one output.

``SpeedMlp(num_inputs, hidden, mean, std, mask)``: ``forward(x)`` maps (N,
num_inputs) to (N,) -- a log speed factor for the regression model, a
failure logit for the failure-rate model. ``mean``/``std`` (from the
training inputs) and ``mask`` (1 = use the input, 0 = ignore it: it is
zeroed after standardising) are buffers, so they travel in the state dict
and a loaded model sees exactly what the trained one did.

``fit(net, x, y, loss, epochs, lr, weight_decay, seed)``: full-batch Adam
(the datasets are a few tens of thousands of rows: one batch is fast and
leaves no sampling order to seed), deterministic for a seed on CPU.
"""

from __future__ import annotations

import numpy as np
import torch
from tqdm import tqdm


class SpeedMlp(torch.nn.Module):
    def __init__(self, num_inputs: int, hidden=(32, 32), mean=None, std=None, mask=None):
        super().__init__()
        layers, width = [], int(num_inputs)
        for h in hidden:
            layers += [torch.nn.Linear(width, int(h)), torch.nn.Tanh()]
            width = int(h)
        layers.append(torch.nn.Linear(width, 1))
        self.body = torch.nn.Sequential(*layers)
        m = torch.zeros(num_inputs) if mean is None else torch.as_tensor(np.asarray(mean), dtype=torch.float32)
        s = torch.ones(num_inputs) if std is None else torch.as_tensor(np.asarray(std), dtype=torch.float32)
        self.register_buffer("mean", m.clone())
        self.register_buffer("std", s.clone())
        k = torch.ones(num_inputs) if mask is None else torch.as_tensor(np.asarray(mask, float), dtype=torch.float32)
        self.register_buffer("mask", k.clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body((x - self.mean) / self.std * self.mask)[:, 0]


class NumpyMlp:
    """The same function as a trained ``SpeedMlp``, in numpy (float64), for
    inference: at these sizes torch's per-call overhead is most of the speed
    adapter's 0.5 ms budget, numpy's a small part of it.
    ``NumpyMlp(net)(x)``: (N, num_inputs) -> (N,)."""

    def __init__(self, net: SpeedMlp):
        lin = [m for m in net.body if isinstance(m, torch.nn.Linear)]
        self.layers = [(m.weight.detach().double().numpy().T.copy(), m.bias.detach().double().numpy().copy())
                       for m in lin]
        self.scale = (net.mask / net.std).detach().double().numpy()
        self.shift = net.mean.detach().double().numpy()

    def __call__(self, x: np.ndarray) -> np.ndarray:
        h = (x - self.shift) * self.scale
        for w, b in self.layers[:-1]:
            h = np.tanh(h @ w + b)
        w, b = self.layers[-1]
        return (h @ w + b)[:, 0]


def standardisation(x: np.ndarray) -> tuple:
    """(mean, std) per column of ``x``; a constant column gets std 1."""
    x = np.asarray(x, float)
    mean = x.mean(axis=0)
    std = x.std(axis=0)
    return mean, np.where(std > 1e-9, std, 1.0)


def fit(net: SpeedMlp, x: np.ndarray, y: np.ndarray, loss, epochs: int, lr: float, weight_decay: float,
        seed: int, sample_weight: np.ndarray | None = None, progress: bool = False) -> list:
    """Train ``net`` in place on (x, y); return the loss per epoch.

    ``loss(output, target, weight)`` -> scalar tensor. The network's initial
    weights are drawn from ``torch.Generator`` seeded with ``seed`` (not the
    global RNG), so the result depends on the seed alone."""
    g = torch.Generator().manual_seed(int(seed))
    with torch.no_grad():
        for p in net.body.parameters():
            if p.ndim == 2:
                bound = 1.0 / np.sqrt(p.shape[1])
                p.copy_(torch.rand(p.shape, generator=g) * 2 * bound - bound)
            else:
                p.zero_()
    # Copies: pandas hands out read-only arrays, which torch warns about sharing.
    xt = torch.tensor(np.asarray(x, dtype=np.float32))
    yt = torch.tensor(np.asarray(y, dtype=np.float32))
    wt = None if sample_weight is None else torch.as_tensor(np.asarray(sample_weight), dtype=torch.float32)
    opt = torch.optim.Adam(net.body.parameters(), lr=lr, weight_decay=weight_decay)
    history = []
    # One thread: for matrices this small, torch's threads only contend (on a
    # loaded 2-core machine training ran ~50x slower with 2); restored after.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for _ in tqdm(range(int(epochs)), desc="training", unit="epoch", disable=not progress, leave=False):
            opt.zero_grad()
            value = loss(net(xt), yt, wt)
            value.backward()
            opt.step()
            history.append(float(value.detach()))
    finally:
        torch.set_num_threads(threads)
    net.eval()
    return history
