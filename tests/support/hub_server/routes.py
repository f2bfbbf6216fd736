"""The URL map of the test Hub: which route answers which method and path."""

from __future__ import annotations

from typing import TYPE_CHECKING

from . import api_files, api_repos
from .plumbing import ApiError, Request, Response
from .storage import PLURAL_TO_TYPE

if TYPE_CHECKING:
    from .server import LocalHub

XET_REFUSAL = ("LocalHub does not implement Xet storage: start the client with the "
               "environment variable HF_HUB_DISABLE_XET=1.")


def is_lfs_transfer(request: Request) -> bool:
    """LFS upload and verify URLs carry a one-time capability; the client sends no token there."""
    return request.segments[:2] == ["_localhub", "lfs"]


def route(hub: LocalHub, request: Request) -> Response:
    method, segments = request.method, request.segments
    if segments[:1] == ["api"]:
        rest = segments[1:]
        if rest == ["whoami-v2"] and method == "GET":
            return api_repos.whoami(hub, request)
        if rest == ["validate-yaml"] and method == "POST":
            return api_repos.validate_yaml(hub, request)
        if rest == ["repos", "create"] and method == "POST":
            return api_repos.create_repo(hub, request)
        if rest == ["repos", "delete"] and method == "DELETE":
            return api_repos.delete_repo(hub, request)
        if len(rest) >= 3 and rest[0] in PLURAL_TO_TYPE:
            return _repo_api(hub, request, PLURAL_TO_TYPE[rest[0]], f"{rest[1]}/{rest[2]}", rest[3:])
    elif is_lfs_transfer(request) and len(segments) == 4:
        if segments[2] == "upload" and method == "PUT":
            return api_files.lfs_upload(hub, request, segments[3])
        if segments[2] == "verify" and method == "POST":
            return api_files.lfs_verify(hub, request, segments[3])
    else:
        repo_type, rest = "model", segments
        if segments[:1] in (["datasets"], ["spaces"]):
            repo_type, rest = PLURAL_TO_TYPE[segments[0]], segments[1:]
        if (len(rest) == 6 and rest[1].endswith(".git") and rest[2:] == ["info", "lfs", "objects", "batch"]
                and method == "POST"):
            return api_files.lfs_batch(hub, request, repo_type, f"{rest[0]}/{rest[1].removesuffix('.git')}")
        if len(rest) >= 5 and rest[2] == "resolve" and method in ("GET", "HEAD"):
            return api_files.resolve_file(hub, request, repo_type, f"{rest[0]}/{rest[1]}", rest[3],
                                          "/".join(rest[4:]))
    raise ApiError(404, f"LocalHub has no route for {method} {request.raw_path}")


def _repo_api(hub: LocalHub, request: Request, repo_type: str, repo_id: str, tail: list[str]) -> Response:
    """``/api/{type}s/{namespace}/{name}/...``"""
    method = request.method
    action = tail[0] if tail else None
    argument = tail[1] if len(tail) > 1 else None
    if not tail and method == "GET":
        return api_repos.repo_info(hub, request, repo_type, repo_id, None)
    if action == "revision" and len(tail) == 2 and method == "GET":
        return api_repos.repo_info(hub, request, repo_type, repo_id, argument)
    if action == "refs" and len(tail) == 1 and method == "GET":
        return api_repos.refs(hub, request, repo_type, repo_id)
    if action == "settings" and len(tail) == 1 and method == "PUT":
        return api_repos.settings(hub, request, repo_type, repo_id)
    if action == "tree" and len(tail) >= 2 and method == "GET":
        return api_repos.tree(hub, request, repo_type, repo_id, argument, "/".join(tail[2:]))
    if len(tail) == 2:
        handlers = {
            ("paths-info", "POST"): api_repos.paths_info, ("commits", "GET"): api_repos.commits,
            ("preupload", "POST"): api_files.preupload, ("commit", "POST"): api_files.create_commit,
            ("branch", "POST"): api_repos.branch, ("branch", "DELETE"): api_repos.branch,
            ("tag", "POST"): api_repos.tag, ("tag", "DELETE"): api_repos.tag,
        }
        handler = handlers.get((action, method))
        if handler is not None:
            return handler(hub, request, repo_type, repo_id, argument)
    if action in ("xet-write-token", "xet-read-token"):
        raise ApiError(501, XET_REFUSAL)
    raise ApiError(404, f"LocalHub has no route for {method} {request.raw_path}")
