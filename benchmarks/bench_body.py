"""Body-model timings on CPU: load, forward/backward, keypoints, proxy, winding numbers.

    python benchmarks/bench_body.py          # warm figures (~1 min)
    python benchmarks/bench_body.py --cold   # also a cold Anny cache build (~75 s more)
    python benchmarks/bench_body.py --threads 1   # when other jobs share the cores

Prints figures only; nothing here asserts on timing.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Callable

import torch

LOAD_SNIPPET = (
    "import time; t = time.perf_counter(); "
    "from contactlab.body import load_body_model; load_body_model('anny'); "
    "print(time.perf_counter() - t)"
)


def median_ms(fn: Callable[[], object], repeats: int = 20, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def timed_subprocess_load(env: dict[str, str]) -> tuple[float, float]:
    """(load seconds inside the process, whole process seconds) in a fresh interpreter."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", LOAD_SNIPPET], env=env, capture_output=True, text=True, check=True)
    return float(done.stdout.strip().splitlines()[-1]), time.perf_counter() - start


def report(label: str, value: float, unit: str = "ms") -> None:
    print(f"{label:58s} {value:9.1f} {unit}")


def bench_load(cold: bool) -> None:
    inner, whole = timed_subprocess_load(dict(os.environ))
    report("Anny warm load, fresh process (import + construct)", inner, "s")
    report("  whole process", whole, "s")
    if cold:
        with tempfile.TemporaryDirectory() as tmp:
            inner, whole = timed_subprocess_load({**os.environ, "CONTACTLAB_CACHE_DIR": tmp})
        report("Anny cold load (cache build in an empty cache dir)", inner, "s")


def two_body_params(model):
    params = model.neutral_params(2)
    params.shape[1] = torch.tensor([0.2, 0.4, 0.6, 0.5, 0.4, 0.5])
    params.transl[1] = torch.tensor([0.25, 0.0, 0.1])
    params.body_pose[:, model.pose_joint_names.index("upperarm01.L")] = torch.tensor([0.0, 0.0, 1.0])
    return params


def bench_forward(model) -> None:
    params = two_body_params(model)
    with torch.no_grad():
        report("Anny forward, 2 bodies (median of 20)", median_ms(lambda: model.forward(params)))
    leaves = params.replace(**{k: v.clone().requires_grad_(True) for k, v in params.tensors().items()})

    def forward_backward():
        out = model.forward(leaves)
        (out.vertices.square().mean() + model.keypoints(out, "body25").square().mean()).backward()

    report("Anny forward + backward, 2 bodies", median_ms(forward_backward))
    with torch.no_grad():
        out = model.forward(params)
        report("keypoints body25 of 2 bodies", median_ms(lambda: model.keypoints(out, "body25")))


def bench_proxy(model) -> None:
    from contactlab.body.proxy import build_proxy, inside, load_proxy, winding_number, winding_number_tree

    start = time.perf_counter()
    proxy = build_proxy(model)
    report(f"proxy build from scratch ({proxy.num_faces} faces, {len(proxy.vertex_index)} vertices)",
           1000 * (time.perf_counter() - start))
    load_proxy(model)  # fills the disk cache if needed
    from contactlab.body import proxy as proxy_module

    proxy_module._MEMO.clear()
    start = time.perf_counter()
    load_proxy(model)
    report("proxy load from disk cache (incl. cache key)", 1000 * (time.perf_counter() - start))

    with torch.no_grad():
        vertices = model.forward(two_body_params(model)).vertices
    faces = proxy.faces_tensor()
    body_a, proxy_b = vertices[:1], proxy.posed(vertices[1:])
    with torch.no_grad():
        report(f"winding number, all {body_a.shape[1]} vertices of A vs B's proxy, fwd",
               median_ms(lambda: winding_number(body_a, proxy_b, faces), repeats=3, warmup=1))
        report("  same, cluster tree (winding_number_tree), fwd",
               median_ms(lambda: winding_number_tree(body_a, proxy_b, faces), repeats=3, warmup=1))
        error = (winding_number_tree(body_a, proxy_b, faces) - winding_number(body_a, proxy_b, faces)).abs().max()
        print(f"  largest |tree - exact|: {float(error):.4f}")
    points = body_a.clone().requires_grad_(True)
    target = proxy_b.clone().requires_grad_(True)
    report("winding number, all vertices, fwd + bwd",
           median_ms(lambda: winding_number(points, target, faces).sum().backward(), repeats=3, warmup=1))
    proxy_a = proxy.posed(body_a)
    leaves = proxy_a.clone().requires_grad_(True)
    report(f"winding number, A's {proxy_a.shape[1]} proxy vertices, fwd + bwd",
           median_ms(lambda: winding_number(leaves, target, faces).sum().backward(), repeats=5, warmup=1))
    low, high = proxy_b.amin(dim=1), proxy_b.amax(dim=1)
    in_box = int(((body_a >= low) & (body_a <= high)).all(-1).sum())
    report(f"inside(), A's vertices vs B's proxy ({in_box} in B's box)",
           median_ms(lambda: inside(body_a, proxy_b, faces), repeats=5, warmup=1))
    report(f"inside(), A's {proxy_a.shape[1]} proxy vertices vs B's proxy",
           median_ms(lambda: inside(proxy_a, proxy_b, faces), repeats=10, warmup=1))
    print(f"  ({int(inside(body_a, proxy_b, faces).sum())} of A's vertices inside B)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cold", action="store_true", help="also time a cold Anny cache build (~75 s)")
    parser.add_argument("--threads", type=int, help="torch threads (default: torch's choice)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    bench_load(args.cold)
    from contactlab.body import load_body_model

    model = load_body_model("anny")
    bench_forward(model)
    bench_proxy(model)


if __name__ == "__main__":
    main()
