"""The PyTorch reference for the update speed: TAO-TD3's updates of one episode written as a
typical paper-style implementation runs them, eager PyTorch on the CPU, one seed.

    pip install torch==2.13.0                        # the CPU build; torch is not a jaxnav dependency
    python bench/torch_anchor.py                     # float32, the critic's backbone shared (as our runs)
    python bench/torch_anchor.py --backbone separate # the actor with an LSTM backbone of its own
    python bench/torch_anchor.py --bf16              # under torch.autocast(cpu, bfloat16)

One episode of updates is what `agents.update` does (SPEC section 6): 10 critic steps and, every
second one, an actor step (5), each on a batch of 64 windows of H = 20 observations (23 numbers),
then soft target updates (tau 0.005) after each actor step. The networks have the paper's sizes:
a 128-64 LeakyReLU feature MLP per observation, an LSTM of 64 over the window, 400-300 LeakyReLU
heads (twin Q, a tanh actor), AdamW (lr 1e-4, weight decay 0.01), target noise 0.2 clipped at 0.5,
gamma 0.99. With `--backbone shared` (our default) the actor reads the critic's backbone, detached,
and only the critic's loss trains it; the target actor reads the target critic's backbone.

It prints the median milliseconds of one episode of updates over `--repeats` rounds (after
`--warm` rounds). Run it right after `python bench/train_throughput.py` on the same machine and
compare the ratio of the two medians, not absolute times: our figure is per seed-episode, with
all seeds in one program. The batches are random tensors (what an update costs does not depend on
their values), drawn once, as a replay sample would be.
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import statistics
import time

import torch
from torch import nn

B, H, OBS, ACT = 64, 20, 23, 2


class Backbone(nn.Module):
    """(B, H, OBS) -> (B, 64): the feature MLP on every observation, then the LSTM's last state."""

    def __init__(self):
        super().__init__()
        self.features = nn.Sequential(nn.Linear(OBS, 128), nn.LeakyReLU(), nn.Linear(128, 64), nn.LeakyReLU())
        self.lstm = nn.LSTM(64, 64, batch_first=True)

    def forward(self, windows):
        _, (h, _) = self.lstm(self.features(windows))
        return h[-1]


def mlp(inputs: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inputs, 400), nn.LeakyReLU(), nn.Linear(400, 300), nn.LeakyReLU(),
                         nn.Linear(300, outputs))


class Critic(nn.Module):
    def __init__(self):
        super().__init__()
        self.backbone, self.q1, self.q2 = Backbone(), mlp(64 + ACT, 1), mlp(64 + ACT, 1)

    def forward(self, h, action):
        z = torch.cat([h, action], -1)
        return self.q1(z), self.q2(z)


class Actor(nn.Module):
    def __init__(self, own_backbone: bool):
        super().__init__()
        self.backbone = Backbone() if own_backbone else None
        self.head = mlp(64, ACT)

    def forward(self, h):
        return torch.tanh(self.head(h))


def make_update(backbone: str, autocast):
    separate = backbone == "separate"
    critic, actor = Critic(), Actor(separate)
    critic_t, actor_t = copy.deepcopy(critic), copy.deepcopy(actor)
    opt_c = torch.optim.AdamW(critic.parameters(), lr=1e-4, weight_decay=0.01)
    opt_a = torch.optim.AdamW(actor.parameters(), lr=1e-4, weight_decay=0.01)
    obs, next_obs = torch.rand(B, H, OBS), torch.rand(B, H, OBS)
    action, reward = torch.rand(B, ACT) * 2 - 1, torch.rand(B, 1)
    not_done = (torch.rand(B, 1) > 0.05).float()

    def actor_h(net_actor, net_critic, windows):
        return net_actor.backbone(windows) if separate else net_critic.backbone(windows).detach()

    def critic_step():
        with torch.no_grad(), autocast():
            noise = (torch.randn_like(action) * 0.2).clamp(-0.5, 0.5)
            next_action = (actor_t(actor_h(actor_t, critic_t, next_obs)) + noise).clamp(-1, 1)
            q1_t, q2_t = critic_t(critic_t.backbone(next_obs), next_action)
            target = reward + 0.99 * not_done * torch.min(q1_t, q2_t)
        with autocast():
            q1, q2 = critic(critic.backbone(obs), action)
            loss = ((q1 - target) ** 2).mean() + ((q2 - target) ** 2).mean()
        opt_c.zero_grad()
        loss.backward()
        opt_c.step()

    def actor_step():
        with autocast():
            h = actor_h(actor, critic, obs)
            q1, _ = critic(critic.backbone(obs).detach() if separate else h, actor(h))
            loss = -q1.mean()
        opt_a.zero_grad()
        loss.backward()
        opt_a.step()  # the critic's gradients from this loss are never applied: zeroed before its step
        with torch.no_grad():
            for net, target in ((critic, critic_t), (actor, actor_t)):
                for p, p_t in zip(net.parameters(), target.parameters()):
                    p_t.mul_(1 - 0.005).add_(p, alpha=0.005)

    def update():
        for i in range(10):
            critic_step()
            if i % 2 == 1:
                actor_step()

    return update


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--backbone", choices=["shared", "separate"], default="shared")
    parser.add_argument("--bf16", action="store_true", help="torch.autocast(cpu, bfloat16): bf16 matmuls, fp32 weights")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--warm", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's own)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    autocast = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if args.bf16 else contextlib.nullcontext
    update = make_update(args.backbone, autocast)
    for _ in range(args.warm):
        update()
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        update()
        times.append(time.perf_counter() - t0)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, backbone {args.backbone}, "
          f"{'bf16 autocast' if args.bf16 else 'float32'}: {1e3 * statistics.median(times):.1f} ms per episode of "
          f"updates (10 critic + 5 actor, batch {B}, H = {H}; median of {args.repeats})")


if __name__ == "__main__":
    main()
