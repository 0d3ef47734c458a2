"""Policies: whatever turns a (scene, task) into a plan.

* ``OraclePolicy`` (``oracle``): the planner's exact plan.
* ``ModelPolicy`` (``model``): a trained checkpoint, with constrained and grounded decoding.
* ``RandomPolicy`` (``random``): the floor, well-formed random answers.
* ``ChatAPIPolicy`` (``api``): any OpenAI-compatible chat endpoint.

Each follows the ``Policy`` protocol (``base``); ``respond(policy, episodes)`` asks any of them and
returns one ``Response`` per episode, with the reason when there is no plan.
"""

from alphaspace.errors import PolicyError
from alphaspace.policies.api import FORMAT_INSTRUCTIONS, ChatAPIPolicy
from alphaspace.policies.base import Episode, EpisodeLike, Policy, Request, Response, instruction_of, respond
from alphaspace.policies.model import ModelPolicy
from alphaspace.policies.oracle import OraclePolicy
from alphaspace.policies.random import RandomPolicy, episode_digest

__all__ = [
    "FORMAT_INSTRUCTIONS",
    "ChatAPIPolicy",
    "Episode",
    "EpisodeLike",
    "ModelPolicy",
    "OraclePolicy",
    "Policy",
    "PolicyError",
    "RandomPolicy",
    "Request",
    "Response",
    "episode_digest",
    "instruction_of",
    "respond",
]
