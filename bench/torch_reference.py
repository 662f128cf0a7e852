#!/usr/bin/python3
"""PyTorch eager reference for bench/bench_model.cpp: the same architecture (src/model/net.cpp)
and the same measurements, so the C++ path can be compared on the same CPU.

Usage: /usr/bin/python3 bench/torch_reference.py [seconds-per-figure] [threads] [lite|paper]
Needs Debian's python3-torch and python3-torchvision (not needed by the project itself).
"""
import sys
import time

import torch
import torch.nn as nn
import torchvision


def scaled(base, width):
    return [max(1, round(c * width)) for c in base]


class CollapseNet(nn.Module):
    def __init__(self, width):
        super().__init__()
        vc = scaled([64, 128, 256, 512, 512], width)
        mc = scaled([16, 32, 32, 64, 128], width)
        dc = scaled([384, 192, 96, 48, 32], width)
        cfg = []
        for b, n in enumerate([2, 2, 3, 3, 3]):
            cfg += [vc[b]] * n + ["M"]
        # torchvision's own VGG feature builder, scaled
        self.vgg = torchvision.models.vgg.make_layers(cfg, batch_norm=False)

        def mask_encoder():
            layers, c_in = [], 1
            for c in mc:
                layers += [nn.Conv2d(c_in, c, 3, padding=1), nn.BatchNorm2d(c), nn.ReLU(True),
                           nn.MaxPool2d(2, 2)]
                c_in = c
            return nn.Sequential(*layers)

        self.extract_encoder = mask_encoder()
        self.support_encoder = mask_encoder()
        self.up = nn.ModuleList()
        self.dec = nn.ModuleList()
        c_in = vc[4] + 2 * mc[4]
        for s in range(5):
            skip = vc[3 - s] if s < 4 else 0
            self.up.append(nn.ConvTranspose2d(c_in, dc[s], 2, stride=2))
            self.dec.append(nn.Sequential(nn.Conv2d(dc[s] + skip, dc[s], 3, padding=1),
                                          nn.BatchNorm2d(dc[s]), nn.ReLU(True)))
            c_in = dc[s]
        self.head = nn.Conv2d(c_in, 4, 1)

    def encode(self, x):
        pools = []
        for layer in self.vgg:
            x = layer(x)
            if isinstance(layer, nn.MaxPool2d):
                pools.append(x)
        return pools

    def decode(self, pools, e, s):
        b = e.shape[0]
        ex = lambda t: t if t.shape[0] == b else t.expand(b, -1, -1, -1)
        x = torch.cat([ex(pools[4]), self.extract_encoder(e), self.support_encoder(s)], 1)
        for i in range(5):
            x = self.up[i](x)
            if i < 4:
                x = torch.cat([x, ex(pools[3 - i])], 1)
            x = self.dec[i](x)
        return self.head(x)

    def forward(self, d, e, s):
        return self.decode(self.encode(d), e, s)


def rate(seconds, per_call, f):
    f()
    t0 = time.perf_counter()
    calls = 0
    while True:
        f()
        calls += 1
        el = time.perf_counter() - t0
        if el >= seconds:
            return calls * per_call / el


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10
    if len(sys.argv) > 2:
        torch.set_num_threads(int(sys.argv[2]))
    print(f"PyTorch {torch.__version__} eager, {torch.get_num_threads()} threads, {seconds:.0f} s per figure")
    print(f"{'preset':6} {'params':>10} {'batch':>5} {'train img/s':>14} {'infer img/s':>14}")
    only = sys.argv[3] if len(sys.argv) > 3 else None
    for preset, width, size in [("lite", 0.25, 128), ("paper", 1.0, 256)]:
        if only and preset != only:
            continue
        torch.manual_seed(1)
        net = CollapseNet(width)
        params = sum(p.numel() for p in net.parameters())
        for batch in [1, 8]:
            d = torch.randn(batch, 3, size, size)
            e = (torch.rand(batch, 1, size, size) > 0.8).float()
            s = (torch.rand(batch, 1, size, size) > 0.8).float()
            label = torch.randint(0, 4, (batch, size, size))
            opt = torch.optim.Adam(net.parameters(), lr=1e-4)
            net.train()

            def step():
                loss = nn.functional.cross_entropy(net(d, e, s), label)
                opt.zero_grad()
                loss.backward()
                opt.step()

            train = rate(seconds, batch, step)
            net.eval()

            def infer():
                with torch.no_grad():
                    net(d, e, s)

            inf = rate(seconds, batch, infer)
            print(f"{preset:6} {params:>10} {batch:>5} {train:>14.2f} {inf:>14.2f}", flush=True)


if __name__ == "__main__":
    main()
