"""The typing task: batched physics + task (core), gymnasium view (typing_env), curricula, noise."""

from vkbd.env.typing_env import ENV_ID, TypingEnv, register

register()  # gymnasium.make(ENV_ID) works once vkbd.env is imported

__all__ = ["ENV_ID", "TypingEnv", "register"]
