from __future__ import annotations

import asyncio
import io
import zipfile
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Response, UploadFile
from fastapi.exceptions import RequestValidationError
from sqlalchemy.orm import Session

from planner import Field, FieldError, field_from_input, parse_field, to_geojson_geometry
from planner.taskdata import is_taskdata, taskdata_field
from protocol.checks import Text
from protocol.plan import FieldInput
from server import crud, orthophoto
from server.api.deps import AppState, CurrentUser, Limit, Offset, SessionDep, StateDep
from server.core.config import Settings
from server.jobs import field_error_location
from server.models import FieldRow, aware
from server.schemas import FieldCreate, FieldPublic, FieldUpdate
from server.stored import field_of

router = APIRouter(prefix="/fields", tags=["fields"])


def _public(row: FieldRow, state: AppState, fld: Field | None = None) -> FieldPublic:
    fld = fld or field_of(row)
    ortho = orthophoto.find(state.settings.data_dir, field_id=row.id)
    return FieldPublic(
        id=row.id,
        geometry=to_geojson_geometry(fld.boundary, fld.projector),
        properties={
            "name": row.name,
            "area_m2": round(row.area_m2, 2),
            "area_ha": round(row.area_m2 / 1e4, 4),
            "holes": len(row.holes),
            "ab_lines": row.guidance,
            "source": row.source,
            "created_at": aware(row.created_at).isoformat(),
            "orthophoto": ortho.public() if ortho is not None else None,
        },
    )


def _invalid(loc: list[str | int], msg: str) -> RequestValidationError:
    return RequestValidationError([{"loc": tuple(loc), "msg": msg, "type": "value_error"}])


def _geometry(obj: dict[str, Any]) -> dict[str, Any]:
    """A GeoJSON geometry, or a Feature's (validated already by the planner)."""
    geom = obj.get("geometry") if obj.get("type") == "Feature" else obj
    return geom if isinstance(geom, dict) else obj


def _built(field_input: FieldInput) -> Field:
    """The planner's field of the input, or a 422 where it points; an empty one (a hole that
    covers the whole boundary) is refused at the holes."""
    try:
        fld = field_from_input(field_input)
    except FieldError as e:
        raise _invalid(field_error_location(e), str(e)) from None
    if fld.boundary.is_empty or not fld.area_m2 > 0:
        where: list[str | int] = ["body", "holes"] if field_input.holes else ["body", "boundary"]
        raise _invalid(where, "nothing is left of the field: its holes cover all of it")
    return fld


def _check_zip(data: bytes, settings: Settings) -> None:
    """A zip's members and their unpacked total within the settings' limits (413 otherwise),
    read from its directory before anything is unpacked."""
    if data[:4] != b"PK\x03\x04":
        return
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as z:
            infos = z.infolist()
    except (zipfile.BadZipFile, ValueError) as e:
        raise _invalid(["body", "file"], f"the file is not a zip we can read ({e})") from None
    # a member's size is bounded by what its header says: zipfile reads no more than that
    unpacked = sum(i.file_size for i in infos)
    if len(infos) > settings.max_zip_members or unpacked > settings.max_unzipped_bytes:
        raise HTTPException(
            status_code=413,
            detail=f"the file: a zip of {len(infos)} members, {unpacked / 2**20:.0f} MB "
            f"unpacked; at most {settings.max_zip_members} members and "
            f"{settings.max_unzipped_mb:g} MB",
        )


def _parse_upload(
    data: bytes, *, label: str, feature: str | None, settings: Settings
) -> tuple[Field, list[dict[str, Any]], str]:
    """The field in an uploaded file, its AB lines and the file's kind (in a worker thread:
    a 20 MB TASKDATA.XML takes seconds)."""
    _check_zip(data, settings)
    guidance: list[dict[str, Any]] = []
    try:
        if is_taskdata(data):
            fld, part = taskdata_field(data, source=label, feature=feature)
            guidance = [{"name": n, **line.model_dump()} for n, line in part.ab_lines]
            kind = "isoxml"
        else:
            fld = parse_field(data, source=label, feature=feature)  # named by its stem
            kind = "wkt" if not data.lstrip().startswith(b"{") else "geojson"
    except FieldError as e:
        msg = f"the form field `feature`: {e}" if e.loc == ("feature",) else str(e)
        raise _invalid(["body", "file"], msg) from None
    if fld.boundary.is_empty or not fld.area_m2 > 0:
        raise _invalid(["body", "file"], "nothing is left of the field: its holes cover all of it")
    return fld, guidance, kind


def _name_free(s: Session, name: str, other_than: str | None = None) -> None:
    """409 if another field of the farm has this name (a farmer tells them apart by it)."""
    if crud.field_named(s, name=name, other_than=other_than) is not None:
        raise HTTPException(
            status_code=409, detail=f"a field named {name!r} exists: give this one another name"
        )


def _free_name(s: Session, name: str) -> str:
    """`name`, or with the first free number after it (a file's own name may be taken)."""
    taken = set(crud.field_names(s, like=name))
    # n fields can take at most n of these
    return next(
        c
        for n in range(1, len(taken) + 2)
        if (c := f"{name} ({n})" if n > 1 else name) not in taken
    )


@router.post("", status_code=201)
def create_field(body: FieldCreate, s: SessionDep, state: StateDep, _: CurrentUser) -> FieldPublic:
    _name_free(s, body.name)
    fld = _built(FieldInput(geometry=body.boundary, holes=body.holes, name=body.name))
    row = crud.create_field(
        s,
        name=body.name,
        boundary=_geometry(body.boundary),
        holes=[_geometry(h) for h in body.holes],
        area_m2=float(fld.area_m2),
    )
    return _public(row, state, fld)


@router.post("/import", status_code=201)
async def import_field(
    file: UploadFile,
    s: SessionDep,
    state: StateDep,
    _: CurrentUser,
    name: Annotated[Text | None, Form(max_length=200)] = None,
    feature: Annotated[
        Text | None, Form(max_length=200, description="the boundary's feature name")
    ] = None,
) -> FieldPublic:
    """A field from a file: GeoJSON (a geometry, Feature or FeatureCollection), WKT, or ISO
    11783-10 TaskData (TASKDATA.XML or a zip): the partfield's boundary with its inner rings
    and obstacles as holes, and its AB lines (in `properties.ab_lines`). `feature` picks the
    feature or partfield where the file has several. A `name` given must be free (409); the
    file's own is numbered if another field has it."""
    if name is not None:
        _name_free(s, name)
    data = await file.read(state.settings.max_upload_bytes + 1)
    if len(data) > state.settings.max_upload_bytes:
        raise HTTPException(status_code=413, detail="the file is over the upload limit")
    fld, guidance, kind = await asyncio.to_thread(
        _parse_upload,
        data,
        label=file.filename or "file",
        feature=feature,
        settings=state.settings,
    )
    row = crud.create_field(
        s,
        name=name or _free_name(s, fld.name or "field"),
        boundary=to_geojson_geometry(fld.boundary, fld.projector),
        holes=[],
        area_m2=float(fld.area_m2),
        guidance=guidance,
        source=kind,
    )
    return _public(row, state)


@router.get("")
def list_fields(
    s: SessionDep, state: StateDep, _: CurrentUser, offset: Offset = 0, limit: Limit = 100
) -> list[FieldPublic]:
    return [_public(r, state) for r in crud.list_fields(s, offset=offset, limit=limit)]


@router.get("/{field_id}")
def get_field(field_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> FieldPublic:
    row = crud.get_field(s, field_id=field_id)
    if row is None:
        raise HTTPException(status_code=404, detail=f"no field {field_id}")
    return _public(row, state)


@router.patch("/{field_id}")
def update_field(
    field_id: str, body: FieldUpdate, s: SessionDep, state: StateDep, _: CurrentUser
) -> FieldPublic:
    """Rename a field, or redraw its boundary or holes while no job has been planned on it."""
    row = crud.get_field(s, field_id=field_id)
    if row is None:
        raise HTTPException(status_code=404, detail=f"no field {field_id}")
    if body.name is not None:
        _name_free(s, body.name, other_than=field_id)
    geometry = body.boundary is not None or body.holes is not None
    if geometry and crud.jobs_of_field(s, field_id=field_id):
        raise HTTPException(
            status_code=409,
            detail="jobs were planned on this field's boundary: import or draw a new field",
        )
    if not geometry:
        crud.update_field(s, row=row, name=body.name)
        return _public(row, state)
    boundary = body.boundary if body.boundary is not None else row.boundary
    holes = body.holes if body.holes is not None else row.holes
    fld = _built(FieldInput(geometry=boundary, holes=holes, name=body.name or row.name))
    crud.update_field(
        s,
        row=row,
        name=body.name,
        boundary=_geometry(boundary),
        holes=[_geometry(h) for h in holes],
        area_m2=float(fld.area_m2),
    )
    return _public(row, state, fld)


@router.post("/{field_id}/orthophoto", status_code=201)
async def upload_orthophoto(
    field_id: str, file: UploadFile, s: SessionDep, state: StateDep, _: CurrentUser
) -> dict[str, Any]:
    """An aerial image to lay under the field on the map: a GeoTIFF with its CRS (1 band grey,
    3 RGB or 4 RGBA). It replaces the field's earlier one; the answer gives its WGS84 bounds."""
    if crud.get_field(s, field_id=field_id) is None:
        raise HTTPException(status_code=404, detail=f"no field {field_id}")
    data = await file.read(state.settings.max_upload_bytes + 1)
    if len(data) > state.settings.max_upload_bytes:
        raise HTTPException(status_code=413, detail="the file is over the upload limit")
    try:
        got = await asyncio.to_thread(
            orthophoto.store,
            state.settings.data_dir,
            field_id=field_id,
            data=data,
            max_pixels=state.settings.max_orthophoto_pixels,
        )
    except orthophoto.OrthophotoTooLargeError as e:
        raise HTTPException(status_code=413, detail=f"the file: {e}") from None
    except orthophoto.OrthophotoError as e:
        raise _invalid(["body", "file"], str(e)) from None
    return got.public()


@router.get("/{field_id}/orthophoto", response_class=Response)
def get_orthophoto(field_id: str, state: StateDep, _: CurrentUser) -> Response:
    """The field's orthophoto as a PNG in Web Mercator (its bounds are in the field's
    `properties.orthophoto`)."""
    got = orthophoto.find(state.settings.data_dir, field_id=field_id)
    if got is None:
        raise HTTPException(status_code=404, detail=f"field {field_id} has no orthophoto")
    return Response(got.png.read_bytes(), media_type="image/png")


@router.delete("/{field_id}", status_code=204)
def delete_field(field_id: str, s: SessionDep, state: StateDep, _: CurrentUser) -> Response:
    row = crud.get_field(s, field_id=field_id)
    if row is None:
        raise HTTPException(status_code=404, detail=f"no field {field_id}")
    jobs = crud.jobs_of_field(s, field_id=field_id)
    if jobs:
        out = [j for j in jobs if j.status in crud.ACTIVE]
        why = (
            f"job {out[0].name!r} is {out[0].status} on it: abort it, then delete its jobs"
            if out
            else f"the field has {len(jobs)} job(s) with their plans and weed maps: "
            "delete them first"
        )
        raise HTTPException(status_code=409, detail=why)
    crud.delete_field(s, row=row)
    orthophoto.remove(state.settings.data_dir, field_id=field_id)
    return Response(status_code=204)
