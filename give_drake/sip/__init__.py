"""Semantic Intent Parsing: prompt, reply parser, object-name scrubbing, backends."""

from give_drake.sip.backends import (BackendError, NoneBackend, RulesBackend, SipBackend,
                                     SipRequest, make_backend)
from give_drake.sip.config import SIP_BACKENDS, PromptConfig
from give_drake.sip.prompt import (FIELDS, OBJECT_NAMES, ParsedReply, ParseError, SemanticTuple,
                                   compose_instruction, contains_object_name, parse_reply,
                                   scrub_object_names, semantic_tuple)

__all__ = [
    "BackendError", "NoneBackend", "RulesBackend", "SipBackend", "SipRequest", "make_backend",
    "SIP_BACKENDS", "PromptConfig", "FIELDS", "OBJECT_NAMES", "ParsedReply", "ParseError",
    "SemanticTuple", "compose_instruction", "contains_object_name", "parse_reply",
    "scrub_object_names", "semantic_tuple",
]
