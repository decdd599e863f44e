"""Branches of an archive's repository, and the commit history of one.

An :class:`~skycast.storage.archive.Archive` reads and commits on one branch (``main``, or the
one its URL or ``branch`` argument names, :func:`~skycast.storage.repository.split_branch`).
:meth:`BranchesMixin.create_branch` makes another at its newest snapshot, sharing every stored
chunk; :meth:`BranchesMixin.delete_branch` deletes one with the versions published on it
(:mod:`~skycast.storage.versions`); :meth:`BranchesMixin.history` lists a branch's commits.
"""

from __future__ import annotations

import icechunk
import pandas as pd

from skycast.errors import SkycastError
from skycast.storage.repository import BRANCH, check_branch_name, with_branch

__all__ = ["BranchesMixin"]


class BranchesMixin:
    """Branch and history methods of :class:`skycast.storage.archive.Archive`."""

    def history(self, n: int = 20) -> list[dict]:
        """The newest ``n`` commits: ``id``, ``written`` (UTC), ``message``."""
        out = []
        for info in self.repo.ancestry(branch=self.branch):
            out.append({"id": info.id, "written": pd.Timestamp(info.written_at),
                        "message": info.message})
            if len(out) >= n:
                break
        return out

    def _repository(self) -> icechunk.Repository:
        if self.repo is None:
            raise SkycastError(f"{self.url}: branches need the archive itself, not a fork")
        return self.repo

    def branches(self) -> list[str]:
        """The repository's branches (``main``, ``current`` once a version is published, and
        those made by :meth:`create_branch`)."""
        return sorted(self._repository().list_branches())

    def create_branch(self, name: str, *, replace: bool = False) -> str:
        """Make branch ``name`` at this archive's newest committed snapshot; returns its URL.

        The new branch shares every chunk stored so far (nothing is copied); commits on it
        change neither this archive's branch nor any other. ``replace`` first deletes a branch
        of that name (its commits stay stored, referenced by nothing, until ``skycast gc``);
        without it an existing branch is an error.
        """
        self._writable()
        repo = self._repository()
        check_branch_name(name, self.location)
        if name in (BRANCH, self.branch):
            raise SkycastError(f"{self.url}: branch {name!r} is the one this archive uses; "
                               "name a new one")
        if name == "current" or name.endswith(".current") or ".version-" in name:
            raise SkycastError(f"{self.location}: branch name {name!r} is kept for versions "
                               "(skycast.storage.versions); name another")
        if name in repo.list_branches():
            if not replace:
                raise SkycastError(f"{self.location}: branch {name!r} exists already "
                                   "(replace=True deletes it first)")
            repo.delete_branch(name)
        repo.create_branch(name, repo.lookup_branch(self.branch))
        return with_branch(self.location, name)

    def delete_branch(self, name: str) -> None:
        """Delete branch ``name`` (not ``main``, nor the one this archive uses) and the versions
        published on it (its ``<name>.current`` branch and ``<name>.version-*`` tags,
        :mod:`~skycast.storage.versions`); its commits stay stored, referenced by nothing,
        until ``skycast gc`` (or icechunk's ``garbage_collect``) removes them."""
        self._writable()
        repo = self._repository()
        if name in (BRANCH, self.branch):
            raise SkycastError(f"{self.url}: branch {name!r} cannot be deleted through itself")
        if name not in repo.list_branches():
            raise SkycastError(f"{self.location}: no branch {name!r}")
        repo.delete_branch(name)
        if f"{name}.current" in repo.list_branches():
            repo.delete_branch(f"{name}.current")
        for tag in repo.list_tags():
            if tag.startswith(f"{name}.version-"):
                repo.delete_tag(tag)
