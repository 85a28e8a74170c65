"""Exceptions the library raises for bad input. The CLI turns each into one line and exit status 2."""


class JoulepathError(Exception):
    """Base class: a problem with what the user gave (file, option, pose), described in one line."""


class TerrainFileError(JoulepathError):
    """A terrain file is missing, empty, corrupt, of an unknown format or holds non-finite values."""


class PlanningError(JoulepathError):
    """Bad planning problem: start or goal off the map or on untraversable ground."""


class ModelFileError(JoulepathError):
    """A model checkpoint is missing, corrupt or was made for another rover."""


class DatasetError(JoulepathError):
    """A dataset directory is missing, empty or inconsistent."""
