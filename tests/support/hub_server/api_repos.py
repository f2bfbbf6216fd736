"""API routes of the test Hub for accounts, repositories, refs and listings.

Each route takes the hub and the request and returns a `Response` (or raises `ApiError`).
"""

from __future__ import annotations

import hashlib
import re
import uuid
from typing import TYPE_CHECKING, Any
from urllib.parse import parse_qs, urlencode

from .plumbing import ApiError, Request, Response, is_truthy, json_response
from .storage import (DEFAULT_BRANCH, NAME_RE, REPO_TYPES, entry_not_found, now_iso, repo_not_found,
                      revision_not_found)

if TYPE_CHECKING:
    from .server import LocalHub

REF_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._/-]{0,254}$")


def readable_repo(hub: LocalHub, request: Request, repo_type: str, repo_id: str) -> dict[str, Any]:
    meta = hub.store.load_meta(repo_type, repo_id)
    if meta["private"] and request.token is None:
        # What the Hub answers anonymous callers of private repos; maps to RepositoryNotFoundError.
        raise repo_not_found(repo_type, repo_id, status=401)
    return meta


# -- account and validation ----------------------------------------------------------------


def whoami(hub: LocalHub, request: Request) -> Response:
    hub.faults.check("whoami")
    if request.token is None:
        raise ApiError(401, "Invalid username or password.")
    return json_response({
        "type": "user", "id": hashlib.sha1(hub.username.encode()).hexdigest()[:24],
        "name": hub.username, "fullname": "LocalHub test user", "email": None,
        "emailVerified": False, "isPro": False, "canPay": False, "orgs": [],
        "auth": {"type": "access_token",
                 "accessToken": {"displayName": "localhub", "role": "write", "createdAt": now_iso()}},
    })


def validate_yaml(hub: LocalHub, request: Request) -> Response:
    hub.faults.check("validate_yaml")
    request.json()  # must be JSON; the metadata itself is accepted as is
    return json_response({"errors": [], "warnings": []})


# -- repositories --------------------------------------------------------------------------


def create_repo(hub: LocalHub, request: Request) -> Response:
    body = request.json()
    hub.faults.check("create_repo")
    repo_type = body.get("type") or "model"
    if repo_type not in REPO_TYPES:
        raise ApiError(400, f"Invalid repo type: {repo_type!r}")
    name, namespace = body.get("name"), body.get("organization") or hub.username
    if (not isinstance(name, str) or not NAME_RE.match(name) or not NAME_RE.match(str(namespace))
            or name.endswith(".git") or "--" in name or ".." in name):
        raise ApiError(400, f"Invalid repo name: {namespace}/{name}")
    repo_id = f"{namespace}/{name}"
    visibility = body.get("visibility")
    private = visibility == "private" if visibility is not None else bool(body.get("private", False))
    url = hub.repo_url(repo_id, repo_type)
    if not hub.store.create(repo_type, repo_id, private):
        raise ApiError(409, f"You already created this {repo_type} repo", extra={"url": url})
    return json_response({"url": url, "name": repo_id, "id": uuid.uuid4().hex[:24]})


def delete_repo(hub: LocalHub, request: Request) -> Response:
    body = request.json()
    hub.faults.check("delete_repo")
    repo_id = f"{body.get('organization') or hub.username}/{body.get('name')}"
    hub.store.delete(body.get("type") or "model", repo_id)
    return json_response({})


def settings(hub: LocalHub, request: Request, repo_type: str, repo_id: str) -> Response:
    body = request.json()
    hub.faults.check("settings")
    with hub.store.lock:
        meta = readable_repo(hub, request, repo_type, repo_id)
        if "visibility" in body:
            meta["private"] = body["visibility"] == "private"
        elif "private" in body:
            meta["private"] = bool(body["private"])
        if "gated" in body:
            meta["gated"] = body["gated"]
        hub.store.save_meta(meta)
    return json_response({})


def repo_info(hub: LocalHub, request: Request, repo_type: str, repo_id: str,
              revision: str | None) -> Response:
    hub.faults.check("repo_info")
    meta = readable_repo(hub, request, repo_type, repo_id)
    sha = hub.store.resolve(meta, revision if revision is not None else DEFAULT_BRANCH)
    commit = hub.store.commit(repo_type, repo_id, sha)
    siblings = []
    for path, entry in sorted(commit["files"].items()):
        sibling: dict[str, Any] = {"rfilename": path}
        if request.flag("blobs"):
            sibling.update({"size": entry["size"], "blobId": entry["oid"]})
            if entry["lfs"]:
                sibling["lfs"] = {"size": entry["size"], "sha256": entry["sha256"],
                                  "pointerSize": entry["pointerSize"]}
        siblings.append(sibling)
    info: dict[str, Any] = {
        "_id": hashlib.sha1(f"{repo_type}/{repo_id}".encode()).hexdigest()[:24], "id": repo_id,
        "author": repo_id.split("/")[0], "sha": sha, "private": meta["private"],
        "gated": meta["gated"], "disabled": False, "createdAt": meta["createdAt"],
        "lastModified": commit["date"], "downloads": 0, "likes": 0, "tags": [],
        "siblings": siblings, "usedStorage": sum(e["size"] for e in commit["files"].values()),
    }
    if repo_type == "model":
        info["modelId"] = repo_id
    expand = request.query.get("expand") or request.query.get("expand[]")
    if expand:  # the Hub then returns only the requested properties
        info = {key: value for key, value in info.items() if key in {"_id", "id", *expand}}
    return json_response(info)


# -- refs ----------------------------------------------------------------------------------


def refs(hub: LocalHub, request: Request, repo_type: str, repo_id: str) -> Response:
    hub.faults.check("refs")
    meta = readable_repo(hub, request, repo_type, repo_id)
    data: dict[str, Any] = {
        "branches": [{"name": name, "ref": f"refs/heads/{name}", "targetCommit": sha}
                     for name, sha in sorted(meta["branches"].items())],
        "tags": [{"name": name, "ref": f"refs/tags/{name}", "targetCommit": tag["commit"]}
                 for name, tag in sorted(meta["tags"].items())],
        "converts": [],
    }
    if request.flag("include_prs"):
        data["pullRequests"] = []
    return json_response(data)


def _check_ref_name(kind: str, name: Any) -> None:
    if not isinstance(name, str) or not REF_NAME_RE.match(name) or ".." in name or name.startswith("refs/"):
        raise ApiError(400, f"Invalid {kind} name: {name!r}")


def branch(hub: LocalHub, request: Request, repo_type: str, repo_id: str, name: str) -> Response:
    body = request.json() if request.method == "POST" else {}
    hub.faults.check("branch")
    with hub.store.lock:
        meta = readable_repo(hub, request, repo_type, repo_id)
        if request.method == "DELETE":
            if name not in meta["branches"]:
                raise revision_not_found(name)
            if name == DEFAULT_BRANCH:
                raise ApiError(403, f"Cannot delete the default branch '{DEFAULT_BRANCH}'")
            del meta["branches"][name]
        else:
            _check_ref_name("branch", name)
            if name in meta["branches"]:
                raise ApiError(409, f"Reference already exists: refs/heads/{name}")
            starting_point = body.get("startingPoint") or DEFAULT_BRANCH
            if not isinstance(starting_point, str):
                raise ApiError(400, f"Invalid startingPoint: {starting_point!r}")
            meta["branches"][name] = hub.store.resolve(meta, starting_point)
        hub.store.save_meta(meta)
    return json_response({})


def tag(hub: LocalHub, request: Request, repo_type: str, repo_id: str, segment: str) -> Response:
    """POST tags the revision `segment` with the body's tag; DELETE removes the tag `segment`."""
    body = request.json() if request.method == "POST" else {}
    hub.faults.check("tag")
    with hub.store.lock:
        meta = readable_repo(hub, request, repo_type, repo_id)
        if request.method == "DELETE":
            if segment not in meta["tags"]:
                raise revision_not_found(segment)
            del meta["tags"][segment]
        else:
            name = body.get("tag")
            _check_ref_name("tag", name)
            if name in meta["tags"]:
                raise ApiError(409, f"Tag already exists: {name}")
            meta["tags"][name] = {"commit": hub.store.resolve(meta, segment), "message": body.get("message")}
        hub.store.save_meta(meta)
    return json_response({})


# -- listings ------------------------------------------------------------------------------


def _folders(files: dict[str, dict[str, Any]]) -> set[str]:
    return {"/".join(path.split("/")[:depth]) for path in files for depth in range(1, path.count("/") + 1)}


def _folder_oid(files: dict[str, dict[str, Any]], folder: str) -> str:
    listing = "\n".join(f"{path}:{e['oid']}" for path, e in sorted(files.items())
                        if path.startswith(folder + "/"))
    return hashlib.sha1(f"tree {folder}\n{listing}".encode()).hexdigest()


def _last_commits(hub: LocalHub, repo_type: str, repo_id: str, head: str,
                  paths: set[str]) -> dict[str, dict[str, Any]]:
    """For each path, the newest commit (from `head` back) that changed it."""

    def signature(files: dict[str, dict[str, Any]], path: str) -> Any:
        if path in files:
            return files[path]["oid"]
        return tuple(sorted((p, e["oid"]) for p, e in files.items() if p.startswith(path + "/")))

    found: dict[str, dict[str, Any]] = {}
    for commit in hub.store.history(repo_type, repo_id, head):
        if len(found) == len(paths):
            break
        parent = commit["parent"]
        parent_files = hub.store.commit(repo_type, repo_id, parent)["files"] if parent else {}
        for path in paths - set(found):
            if signature(commit["files"], path) != signature(parent_files, path):
                found[path] = {"id": commit["id"], "title": commit["message"], "date": commit["date"]}
    return found


def _entries(hub: LocalHub, repo_type: str, repo_id: str, sha: str, paths: list[str],
             expand: bool) -> list[dict[str, Any]]:
    files = hub.store.commit(repo_type, repo_id, sha)["files"]
    folders = _folders(files)
    entries = []
    for path in paths:
        if path in files:
            entry = files[path]
            data: dict[str, Any] = {"type": "file", "oid": entry["oid"], "size": entry["size"], "path": path}
            if entry["lfs"]:
                data["lfs"] = {"oid": entry["sha256"], "size": entry["size"], "pointerSize": entry["pointerSize"]}
            entries.append(data)
        elif path in folders:
            entries.append({"type": "directory", "oid": _folder_oid(files, path), "path": path})
    if expand and entries:
        last = _last_commits(hub, repo_type, repo_id, sha, {entry["path"] for entry in entries})
        for entry in entries:
            if entry["path"] in last:
                entry["lastCommit"] = last[entry["path"]]
    return entries


def _paginate(hub: LocalHub, request: Request, items: list[Any], render: Any = None) -> Response:
    """One page of `items` with a GitHub-style ``Link: <...>; rel="next"`` header."""
    try:
        cursor = max(int(request.param("cursor") or 0), 0)
        limit = max(int(request.param("limit") or hub.tree_page_size), 1)
    except ValueError:
        raise ApiError(400, "Invalid cursor or limit") from None
    page = items[cursor: cursor + limit]
    headers = {}
    if cursor + limit < len(items):
        query = {name: values[0] for name, values in request.query.items()}
        query["cursor"] = str(cursor + limit)
        headers["Link"] = f'<{hub.endpoint}{request.raw_path}?{urlencode(query)}>; rel="next"'
    return json_response(render(page) if render else page, headers=headers)


def tree(hub: LocalHub, request: Request, repo_type: str, repo_id: str, revision: str,
         path: str) -> Response:
    hub.faults.check("tree")
    sha = hub.store.resolve(readable_repo(hub, request, repo_type, repo_id), revision)
    files = hub.store.commit(repo_type, repo_id, sha)["files"]
    path = path.strip("/")
    folders = _folders(files)
    if path and path not in folders:
        raise entry_not_found(path, sha, f"'{path}' is not a folder of revision '{revision}'")
    prefix = f"{path}/" if path else ""
    if request.flag("recursive"):
        paths = sorted([p for p in files if p.startswith(prefix)] + [f for f in folders if f.startswith(prefix)])
    else:
        paths = sorted({prefix + p[len(prefix):].split("/", 1)[0] for p in files if p.startswith(prefix)})
    expand = request.flag("expand")
    return _paginate(hub, request, paths, lambda page: _entries(hub, repo_type, repo_id, sha, page, expand))


def paths_info(hub: LocalHub, request: Request, repo_type: str, repo_id: str, revision: str) -> Response:
    if "json" in (request.headers.get("Content-Type") or "").lower():
        body = request.json()
        paths, expand = body.get("paths") or [], bool(body.get("expand"))
    else:  # the client sends a form: paths=a&paths=b&expand=False
        form = parse_qs(request.body().decode("utf-8"), keep_blank_values=True)
        paths, expand = form.get("paths", []), is_truthy((form.get("expand") or ["false"])[0])
    hub.faults.check("paths_info")
    if isinstance(paths, str):
        paths = [paths]
    sha = hub.store.resolve(readable_repo(hub, request, repo_type, repo_id), revision)
    wanted = list(dict.fromkeys(str(path).strip("/") for path in paths))
    return json_response(_entries(hub, repo_type, repo_id, sha, wanted, expand))  # missing paths are omitted


def commits(hub: LocalHub, request: Request, repo_type: str, repo_id: str, revision: str) -> Response:
    hub.faults.check("commits")
    sha = hub.store.resolve(readable_repo(hub, request, repo_type, repo_id), revision)
    formatted = "formatted" in request.query.get("expand[]", [])
    items = []
    for commit in hub.store.history(repo_type, repo_id, sha):
        item = {"id": commit["id"], "title": commit["message"], "message": commit["description"],
                "authors": [{"user": commit["author"]}], "date": commit["date"]}
        if formatted:
            item["formatted"] = {"title": commit["message"], "message": commit["description"]}
        items.append(item)
    return _paginate(hub, request, items)
