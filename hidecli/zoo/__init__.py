"""Trained layers as artifacts: the file format, the zoo, references (zoo name, path, hf://),
composition of a planner with a controller, and sharing through the Hugging Face hub.

    save_artifact(path, tensors, meta) / load_artifact(ref, kind=...)   hidecli.zoo.artifact
    resolve(ref, kind=...) / resolve_all(...)                           hidecli.zoo.refs
    list_zoo() / verify_zoo() / add_to_zoo(...) / next_version(...)     hidecli.zoo.zoo
    compose(planner_ref, controller_ref) / load_composed(path)          hidecli.zoo.compose
    push(...) / pull(...)                                               hidecli.zoo.hub
    model_card(metas)                                                   hidecli.zoo.card

Nothing here imports torch until tensors are made or loaded.
"""

from hidecli.zoo.artifact import (FORMAT, REQUIRED_FIELDS, Artifact, ArtifactFormatWarning, ArtifactMeta,
                                  load_artifact, read_meta, register_expected_shapes, save_artifact,
                                  software_versions, tensor_checksum, verify_file)
from hidecli.zoo.compose import ComposedAgent, check_fit, compose, load_composed, write_manifest
from hidecli.zoo.interface import ControllerInterface, PlannerInterface
from hidecli.zoo.refs import HubLocation, Resolved, resolve, resolve_all
from hidecli.zoo.zoo import add_to_zoo, list_zoo, next_version, verify_zoo, zoo_path

__all__ = [
    "FORMAT", "REQUIRED_FIELDS", "Artifact", "ArtifactFormatWarning", "ArtifactMeta", "ComposedAgent",
    "ControllerInterface", "HubLocation", "PlannerInterface", "Resolved", "add_to_zoo", "check_fit", "compose",
    "list_zoo", "load_artifact", "load_composed", "next_version", "read_meta", "register_expected_shapes",
    "resolve", "resolve_all", "save_artifact", "software_versions", "tensor_checksum", "verify_file",
    "verify_zoo", "write_manifest", "zoo_path",
]
