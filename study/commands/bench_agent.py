"""``study bench agent``: throughput and memory of our agent next to the plain DrQ-v2 one."""

from __future__ import annotations

import dataclasses
import json

import click


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _bytes(value) -> str:
    """A size in bytes as the plan prints sizes (MB, GB: study.launch.resources.fmt); a negative delta keeps its sign."""
    from study.launch.resources import fmt

    return ("-" if value < 0 else "") + fmt(abs(float(value)))


@click.command("agent")
@click.option("--device", default="cpu", show_default=True, metavar="DEVICE",
              help="Torch device to measure on: cpu, cuda or cuda:N.")
@click.option("--batch", default=None, type=click.IntRange(min=2),
              help="Update batch size. Default: the paper's 256 (8 with --tiny).")
@click.option("--tiny", is_flag=True, help="Tiny sizes (CI: well under a minute on 2 CPU cores); the figures "
                                          "then only show that everything runs.")
@click.option("--task", default="cartpole_balance", show_default=True, help="DMC task for the environment figures.")
@click.option("--threads", default=None, type=click.IntRange(min=1),
              help="torch intra-op threads. Default: torch's (one per core).")
@click.option("--channels-last/--no-channels-last", default=True, show_default=True,
              help="SpeedConfig.channels_last for our agent.")
@click.option("--compile", "compile_", is_flag=True, help="SpeedConfig.compile: torch.compile our networks.")
@click.option("--cuda-graphs", is_flag=True, help="SpeedConfig.cuda_graphs (with --compile, on CUDA).")
@click.option("--amp", type=click.Choice(["off", "bf16"]), default="off", show_default=True,
              help="SpeedConfig.amp: mixed precision of our agent's forwards (changes results slightly).")
@click.option("--replay-on-device", is_flag=True, help="SpeedConfig.replay_on_device: frames stored on --device.")
@click.option("--reuse-cpu-memory/--no-reuse-cpu-memory", default=True, show_default=True,
              help="SpeedConfig.reuse_cpu_memory: on CPU, also time the updates with freed memory kept for reuse.")
@click.option("--json", "as_json", is_flag=True, help="Print the figures as one JSON object.")
def bench_agent(device, batch, tiny, task, threads, channels_last, compile_, cuda_graphs, amp, replay_on_device,
                reuse_cpu_memory,
                as_json):
    """Updates/s at the paper's batch, env steps/s, frames/s end to end, replay bytes per transition and peak
    RSS, for our agent and the plain DrQ-v2 implementation measured in the same run."""
    from agent import bench
    from agent.config import SpeedConfig

    size = bench.TINY if tiny else bench.FULL
    if batch is not None:
        size = dataclasses.replace(size, batch=batch)
    speed = SpeedConfig(channels_last=channels_last, compile=compile_, cuda_graphs=cuda_graphs, amp=amp,
                        replay_on_device=replay_on_device, reuse_cpu_memory=reuse_cpu_memory)
    result = bench.run(device=device, size=size, task=task, speed=speed, threads=threads)
    if as_json:
        click.echo(json.dumps(result, indent=1))
        return
    from rich.console import Console

    Console(width=120).print(figures_table(result, tiny))


def figures_table(result: dict, tiny: bool):
    """The bench's figures (``result``, as ``--json`` prints them) as a table, sizes in MB/GB."""
    from rich.table import Table

    table = Table(title=f"study bench agent ({'tiny' if tiny else 'full'}, {result['device']}, "
                        f"{result['threads']} threads, load {result['load_1min_before']})")
    for col in ("figure", "ours", "plain", "ratio"):
        table.add_column(col, justify="left" if col == "figure" else "right")
    pairs = [(f"update at batch {result['batch']}, s", "update_s", "update_speedup"),
             ("updates/s", "updates_per_s", None),
             ("act forward, s", "act_s", None),
             ("train frames/s (no eval)", "train_frames_per_s", None),
             ("frames/s end to end", "end_to_end_frames_per_s", "end_to_end_speedup"),
             ("replay bytes/transition", "replay_bytes_per_transition", "replay_memory_ratio")]
    if "update_s_ours_reused_memory" in result:
        pairs.insert(1, ("same, freed CPU memory reused, s", "update_s", "update_speedup", "_reused_memory"))
    for label, key, ratio, *suffix in pairs:
        end = suffix[0] if suffix else ""
        table.add_row(label, _fmt(result[f"{key}_ours{end}"]), _fmt(result[f"{key}_plain{end}"]),
                      _fmt(result[ratio + end]) if ratio else "")
    for label, key in [("env steps/s (84x84 render)", "env_steps_per_s"),
                       (f"eval lockstep step of {result['eval_envs']} envs, s", "eval_lockstep_s"),
                       ("replay sample (batch), s", "replay_sample_s"),
                       ("replay sample / update", "replay_sample_fraction_of_update"),
                       (f"replay size, {result['replay_transitions']} transitions", "replay_nbytes"),
                       ("replay RSS delta, same", "replay_rss_delta_bytes"),
                       ("max relative loss gap ours vs plain", "max_relative_loss_gap"),
                       ("peak RSS", "peak_rss_bytes")]:
        table.add_row(label, _bytes(result[key]) if key.endswith(("_bytes", "nbytes")) else _fmt(result[key]), "", "")
    return table


COMMANDS: list = []
BENCH_COMMANDS = [bench_agent]
