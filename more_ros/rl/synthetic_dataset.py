"""An in-memory stand-in for MoreDataset with the same item contract (more_ros/data/dataset.py).

Each episode shows one coloured shape on a grey floor that grows as the robot
"approaches" it over ``EPISODE_FRAMES`` frames; the instruction names it.
The correct (expert) command is a function of what is seen:

    colour -> forward speed vx, shape -> gait, horizontal position -> yaw rate wz,
    T = 1 on the last frame.

Expert episodes follow it and succeed (reward 1 on their last frame);
sub-optimal episodes take random bins and fail. Frames are drawn on demand,
deterministically from (seed, episode), so N can be large without memory.
"""
from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from more_ros import command

EPISODE_FRAMES = 5
COLOURS = {"red": (220, 40, 40), "green": (40, 200, 60), "blue": (40, 80, 230), "yellow": (230, 210, 40)}
SPEED_BY_COLOUR = {"red": 0.8, "green": 0.4, "blue": -0.4, "yellow": 0.0}
GAIT_BY_SHAPE = {"cube": "trot", "ball": "bound"}


class SyntheticDataset(Dataset):
    def __init__(self, num_frames: int, seed: int = 0, image_size: int = 120, suboptimal_fraction: float = 0.3,
                 n_step: int = 1):
        self.num_episodes = max(1, num_frames // EPISODE_FRAMES)
        self.n_step = int(n_step)  # next_image: n_step frames on, or the episode's last (MoreDataset's rule)
        self.seed, self.image_size = seed, image_size
        rng = np.random.default_rng(seed)
        self.colour = rng.choice(list(COLOURS), self.num_episodes)
        self.shape = rng.choice(list(GAIT_BY_SHAPE), self.num_episodes)
        self.x_offset = rng.uniform(-0.6, 0.6, self.num_episodes)      # of the image half-width
        self.suboptimal = rng.random(self.num_episodes) < suboptimal_fraction
        self.random_bins = rng.integers(0, command.NUM_BINS, (self.num_episodes, EPISODE_FRAMES, command.NUM_DIMS))
        self.episode_index = np.repeat(np.arange(self.num_episodes), EPISODE_FRAMES)
        self.qualities = [q for e in range(self.num_episodes)
                          for q in ["suboptimal" if self.suboptimal[e] else "expert"] * EPISODE_FRAMES]

    def __len__(self) -> int:
        return self.num_episodes * EPISODE_FRAMES

    def expert_command(self, episode: int, frame: int) -> np.ndarray:
        last = frame == EPISODE_FRAMES - 1
        return command.make_command(GAIT_BY_SHAPE[self.shape[episode]], vx=SPEED_BY_COLOUR[self.colour[episode]],
                                    wz=-0.8 * self.x_offset[episode], T=1.0 if last else 0.0)

    def render(self, episode: int, frame: int) -> np.ndarray:
        s = self.image_size
        img = np.full((s, s, 3), 110, np.uint8)
        img[s // 2:] = 80  # floor
        radius = s * (0.08 + 0.05 * frame)
        cx, cy = s / 2 * (1 + self.x_offset[episode]), s * 0.55
        yy, xx = np.mgrid[0:s, 0:s]
        if self.shape[episode] == "ball":
            mask = (xx - cx) ** 2 + (yy - cy) ** 2 <= radius ** 2
        else:
            mask = (abs(xx - cx) <= radius) & (abs(yy - cy) <= radius)
        img[mask] = COLOURS[self.colour[episode]]
        return img

    def bins(self, episode: int, frame: int) -> np.ndarray:
        """The logged action's bins: a sub-optimal episode's random ones, else the expert's."""
        if self.suboptimal[episode]:
            return self.random_bins[episode, frame]
        return command.encode(self.expert_command(episode, frame))

    def __getitem__(self, index: int) -> dict:
        if not 0 <= index < len(self):
            raise IndexError(index)
        episode, frame = divmod(int(index), EPISODE_FRAMES)
        last = frame == EPISODE_FRAMES - 1
        later = frame if last else min(frame + self.n_step, EPISODE_FRAMES - 1)
        bins = self.bins(episode, frame)
        success = not self.suboptimal[episode]
        image = torch.from_numpy(self.render(episode, frame))
        return {
            "image": image,
            "next_image": image if last else torch.from_numpy(self.render(episode, later)),
            "next_executed_tokens": torch.tensor(self.bins(episode, later), dtype=torch.int64),
            "instruction": f"go to the {self.colour[episode]} {self.shape[episode]}",
            "action": torch.tensor(command.decode(bins), dtype=torch.float32),
            "action_tokens": torch.tensor(bins, dtype=torch.int64),
            "executed_tokens": torch.tensor(bins, dtype=torch.int64),
            "executed_known": torch.tensor(True),
            "reward": torch.tensor(1.0 if (last and success) else 0.0, dtype=torch.float32),
            "done": torch.tensor(last),
            "success": torch.tensor(success),
            "truncated": torch.tensor(False),
            "steps_to_end": torch.tensor(EPISODE_FRAMES - 1 - frame, dtype=torch.int64),
            "last_reward": torch.tensor(1.0 if success else 0.0, dtype=torch.float32),
            "episode_truncated": torch.tensor(False),
            "episode_index": torch.tensor(episode, dtype=torch.int64),
            "frame_index": torch.tensor(frame, dtype=torch.int64),
            "quality": "suboptimal" if self.suboptimal[episode] else "expert",
        }
