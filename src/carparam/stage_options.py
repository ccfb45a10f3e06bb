"""Options of a stage: its car.toml ``[options.<name>]`` table validated strictly, every problem in one error."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Self

from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator
from pydantic_core import ErrorDetails, PydanticCustomError

from carparam.errors import InputFileError


def _describe_expected(err: ErrorDetails) -> str:
    ctx = err.get("ctx") or {}
    if err["type"] == "extra_forbidden":
        return "unknown option"
    if "expected" in ctx:
        return f"expected {ctx['expected']}"
    return err["msg"][0].lower() + err["msg"][1:] if err.get("msg") else err["type"]


def _leaf_types(annotation) -> set:
    """The plain types an annotation admits (``tuple[float, ...] | None`` -> {float, NoneType})."""
    import typing

    args = typing.get_args(annotation)
    if not args:
        return {annotation}
    out: set = set()
    for a in args:
        if a is not Ellipsis:
            out |= _leaf_types(a)
    return out


_NUMBERS = {int, float}


def _strict_problem(value, leaves: set) -> str | None:
    """What a field admitting ``leaves`` expects where ``value`` would need a conversion, or None.

    ``"number"``, ``"integer"``, ``"boolean (true or false)"``, with ``" (write it without quotes)"`` for a string.
    """
    quoted = " (write it without quotes)" if isinstance(value, str) else ""
    if isinstance(value, (str, bool)) and type(value) not in leaves and leaves & _NUMBERS:
        return ("number" if float in leaves else "integer") + quoted
    if isinstance(value, (str, int, float)) and type(value) not in leaves and bool in leaves - _NUMBERS:
        if not leaves & _NUMBERS:
            return "boolean (true or false)" + quoted
    return None


class StageOptions(BaseModel):
    """Base of every stage's options: frozen, unknown keys refused, no value converted by type.

    Subclasses declare fields with types, defaults and bounds (``Field(gt=0)``); cross-field checks
    go in a ``model_validator(mode="after")`` raising ``ValueError``. Build from car.toml with
    :meth:`from_table`. ``model_json_schema()`` gives the schema of the UI's run form. Every field is
    strict without declaring it: a quoted number (``max_pressure_bar = "120"``), a boolean where a
    number is expected or a number where a boolean is, as a value or as an item of a list option
    (``load_factors = [1.0, "1.2"]``), is refused, never converted. An integer for a float field
    stays accepted (TOML writes ``120`` for ``120.0``), and a list for a tuple field.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _strict_values(cls, value, info: ValidationInfo):
        if info.field_name is None:
            return value
        leaves = _leaf_types(cls.model_fields[info.field_name].annotation)
        if isinstance(value, (list, tuple)):
            for i, item in enumerate(value, 1):
                expected = None if isinstance(item, (list, tuple, dict)) else _strict_problem(item, leaves)
                if expected is not None:
                    raise PydanticCustomError(
                        "strict_item",
                        "item {i} = {item} is a {kind}; expected a {want}",
                        {"i": i, "item": repr(item), "kind": type(item).__name__, "want": expected},
                    )
            return value
        expected = None if isinstance(value, dict) else _strict_problem(value, leaves)
        if expected is not None:
            noun, _, quoted = expected.partition(" (write")
            raise PydanticCustomError(
                "strict_value",
                "input should be a valid {noun}, not a {kind}{quoted}",
                {"noun": noun, "kind": type(value).__name__, "quoted": f" (write{quoted}" if quoted else ""},
            )
        return value

    @classmethod
    def from_table(cls, table: dict | None, *, stage: str, path=None) -> Self:
        """Validate ``[options.<stage>]``.

        Parameters
        ----------
        table : dict or None
            The raw table from car.toml.
        stage : str
            Stage name (for the message).
        path : path, optional
            The car.toml, named in the message.

        Raises
        ------
        InputFileError
            One message listing every problem: ``[options.<stage>] <key> = <value>: <what was
            expected>``.
        """
        table = dict(table or {})
        try:
            return cls.model_validate(table)
        except ValidationError as exc:
            problems = []
            for err in exc.errors():
                loc = ".".join(str(p) for p in err["loc"])
                if err["type"] == "extra_forbidden":
                    known = ", ".join(cls.model_fields)
                    problems.append(
                        f"[options.{stage}] {loc} = {err['input']!r}: unknown option; expected one of "
                        f"{known or '(none: this stage takes no options)'}"
                    )
                elif err["type"] == "missing":
                    problems.append(
                        f"[options.{stage}] {loc} missing; expected a value "
                        f"({cls.model_fields[loc].description or 'required'})"
                        if loc in cls.model_fields
                        else f"[options.{stage}] {loc} missing"
                    )
                elif loc:
                    problems.append(f"[options.{stage}] {loc} = {err['input']!r}: {_describe_expected(err)}")
                else:  # a cross-field check (or a nested reader's own message)
                    msg = err["msg"].removeprefix("Value error, ")
                    problems.append(msg if msg.startswith(f"[options.{stage}]") else f"[options.{stage}]: {msg}")
            raise InputFileError("; ".join(problems), path) from None


class NoOptions(StageOptions):
    """A stage without options: any key in its table is an error."""


@dataclass(frozen=True)
class OptionExamples:
    """Two bad entries of a stage's options table, which the registry test expects refused.

    Parameters
    ----------
    wrong_type : tuple
        ``(key, value)``: a value of the wrong type (a list where a number is expected, ...).
    out_of_range : tuple
        ``(key, value, expected)``: a value outside the bounds and pydantic's words for them
        (``"greater than 0"``).
    """

    wrong_type: tuple
    out_of_range: tuple
