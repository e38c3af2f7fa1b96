from __future__ import annotations

from fastapi import APIRouter, HTTPException

from server import crud
from server.api.deps import AdminUser, AppState, CurrentUser, SessionDep, StateDep
from server.models import VehicleRow
from server.schemas import VehicleCreate, VehicleCreated, VehiclePublic
from server.vehicles import read_vehicles

router = APIRouter(prefix="/vehicles", tags=["vehicles"])


def _created(state: AppState, row: VehicleRow, password: str) -> VehicleCreated:
    """The answer with the credentials, once the embedded router has them (`zenoh_active`:
    whether it takes them already)."""
    active = True  # no auth, or an external router: its own configuration decides
    if state.router is not None:
        active = bool(state.router.add_vehicle(row.zenoh_user, password))
    return VehicleCreated(
        id=row.id,
        name=row.name,
        zenoh_user=row.zenoh_user,
        zenoh_password=password,
        zenoh_active=active,
    )


@router.post("", status_code=201)
def create_vehicle(
    body: VehicleCreate, s: SessionDep, state: StateDep, _: AdminUser
) -> VehicleCreated:
    """Register a vehicle; its Zenoh credentials are in this answer only. `zenoh_active`:
    whether the router takes them already (else once no job is running)."""
    if crud.get_vehicle(s, vehicle_id=body.id) is not None:
        raise HTTPException(status_code=409, detail=f"vehicle {body.id!r} exists")
    row, password = crud.create_vehicle(s, vehicle_id=body.id, name=body.name)
    return _created(state, row, password)


@router.post("/{vehicle_id}/credentials")
def new_credentials(
    vehicle_id: str, s: SessionDep, state: StateDep, _: AdminUser
) -> VehicleCreated:
    """A new Zenoh password for the vehicle (the old one stops working when the router
    takes the new one); in this answer only."""
    row = crud.get_vehicle(s, vehicle_id=vehicle_id)
    if row is None:
        raise HTTPException(status_code=404, detail=f"no vehicle {vehicle_id}")
    return _created(state, row, crud.new_vehicle_password(s, row=row))


@router.get("")
def list_vehicles(s: SessionDep, state: StateDep, _: CurrentUser) -> list[VehiclePublic]:
    """Each vehicle with its live state from the bridge."""
    return read_vehicles(s, bridge=state.bridge)
