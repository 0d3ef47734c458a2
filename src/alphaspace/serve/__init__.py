"""Serving plans over HTTP: ``alphaspace serve`` (``serve.app``), with dynamic batching
(``serve.batcher``) and the EB-Manipulation and published-server formats (``serve.eb``)."""

from alphaspace.serve.app import ServeSettings, create_app
from alphaspace.serve.batcher import Batcher

__all__ = ["Batcher", "ServeSettings", "create_app"]
