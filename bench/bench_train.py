"""Training steps per second at batch 8 and inference ms per sample, paper-size models, random inputs on CPU."""

import argparse
import time

import torch

from alfredfc.model import ModelConfig, Regions, SampleBatch, Text, build_model, compute_outputs


def random_batch(size: int, tokens: int, regions: int) -> SampleBatch:
    def reg(n):
        return Regions(torch.randn(size, n, 1024), torch.rand(size, n, 7), torch.ones(size, n, dtype=torch.bool))

    labels = torch.randint(0, 2, (size,))
    return SampleBatch(Text(torch.randint(5, 30522, (size, tokens)), torch.ones(size, tokens, dtype=torch.bool)),
                       reg(1), reg(1), reg(regions), reg(regions), labels, labels, labels)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    figures = []
    for kind in ("shefu", "tdu"):
        torch.manual_seed(0)
        config = ModelConfig(kind=kind)
        model = build_model(config).to(device)
        optimizer = torch.optim.Adam(model.parameters(), lr=8e-5)
        batch = random_batch(8, 16, config.context_regions).to(device)
        start = time.perf_counter()
        for _ in range(args.steps):
            optimizer.zero_grad()
            compute_outputs(model, batch).loss.backward()
            optimizer.step()
        steps_per_second = args.steps / (time.perf_counter() - start)
        model.eval()
        big = random_batch(64, 16, config.context_regions).to(device)
        with torch.no_grad():
            compute_outputs(model, big)
            start = time.perf_counter()
            compute_outputs(model, big)
        ms = 1000 * (time.perf_counter() - start) / 64
        print(f"{kind}: {steps_per_second:.2f} training steps/s at batch 8; {ms:.2f} ms inference per sample")
        figures.append(f"{kind} {steps_per_second:.2f} steps/s, {ms:.2f} ms/sample")
    print(f"summary: {'; '.join(figures)} ({device}, {torch.get_num_threads()} threads)")


if __name__ == "__main__":
    main()
