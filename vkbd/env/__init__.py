"""The typing task: batched physics + task (core), gymnasium/SB3 views (typing_env), curricula, noise."""

from vkbd.env.typing_env import ENV_ID, TypingEnv, TypingVecEnv, register

register()  # gymnasium.make("vkbd/Typing-v0") works once vkbd.env is imported

__all__ = ["ENV_ID", "TypingEnv", "TypingVecEnv", "register"]
