"""Energy at the source (docs/model.md §8): fuel litres or battery kWh from traction energy at the wheel.

Traction energy ``E`` (J, at the wheel) is what the solver and the envs measure; what the tank or
the accumulator delivers is a separate, documented conversion that depends on the powertrain:

* **Combustion** (``kind: combustion``)::

      fuel [l] = E / η_tank→wheel / (LHV [J/kg] · ρ_fuel [kg/l])

  ``η_tank→wheel`` is the average efficiency from the fuel's chemical energy to the wheel (engine
  brake efficiency × driveline), ``LHV`` the fuel's lower heating value.
* **Electric** (``kind: electric``)::

      battery [J] = E / η_drive − η_regen · E_regen

  ``η_drive`` is accumulator → wheel (inverter, motor, driveline); ``E_regen`` the braking work at
  the wheel the motor can take back, per braking interval ``min(F_brake, F_motor(v), P_regen / v)``
  above ``regen_min_speed_m_s``; ``η_regen`` wheel → accumulator. FSAE D.13.5.2 gives full credit
  for regenerated energy, so the battery figure is the net one.

This module imports nothing from the package's vehicle model, so ``models/vehicle.py`` can hold an
optional ``energy:`` section of these types without an import cycle.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

J_PER_KWH = 3.6e6

# Lower heating value [MJ/kg] and density [kg/l] of the two FS fuels (defaults; override per car).
FUEL_PROPERTIES = {
    # EN 228 petrol (RON 98): LHV 42.9–43.2 MJ/kg, density 0.720–0.775 kg/l at 15 °C.
    "petrol": {"lhv_mj_kg": 43.0, "density_kg_l": 0.745},
    # E85 (EN 15293): about 29 MJ/kg from 85 % ethanol (26.8 MJ/kg) and 15 % petrol; density 0.78 kg/l.
    "e85": {"lhv_mj_kg": 29.2, "density_kg_l": 0.781},
}

_Eff = Annotated[float, Field(gt=0, le=1.0, allow_inf_nan=False)]


class CombustionSource(BaseModel):
    """Fuel tank → wheel. Defaults: petrol, 25 % tank-to-wheel (a 600 cc four-cylinder's average
    brake efficiency over an endurance lap ≈ 27 % × chain drive 0.93)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["combustion"] = "combustion"
    fuel: Literal["petrol", "e85"] = "petrol"
    tank_to_wheel_efficiency: _Eff = 0.25
    lower_heating_value_mj_kg: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    density_kg_l: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None

    @property
    def lhv_j_per_l(self) -> float:
        """Chemical energy per litre of fuel [J/l]."""
        props = FUEL_PROPERTIES[self.fuel]
        lhv = self.lower_heating_value_mj_kg or props["lhv_mj_kg"]
        rho = self.density_kg_l or props["density_kg_l"]
        return lhv * 1e6 * rho

    def fuel_litres(self, traction_energy_j: float) -> float:
        """Fuel burnt for a traction energy at the wheel [l]."""
        return traction_energy_j / self.tank_to_wheel_efficiency / self.lhv_j_per_l


class ElectricSource(BaseModel):
    """Accumulator → wheel, with regenerative braking."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["electric"] = "electric"
    drive_efficiency: _Eff = Field(0.89, description="accumulator → wheel (inverter × motor × chain)")
    regen_efficiency: Annotated[float, Field(ge=0, le=1.0, allow_inf_nan=False)] = Field(
        0.85, description="wheel → accumulator while braking")
    regen_power_limit_w: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        30000.0, description="largest charging power the accumulator accepts [W] (at the wheel)")
    regen_min_speed_m_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        1.39, description="no regeneration below this speed [m/s]")
    accumulator_power_limit_w: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(
        80000.0, description="rule limit on the power drawn from the accumulator [W]")
    capacity_kwh: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None

    def battery_kwh(self, traction_energy_j: float, regen_wheel_energy_j: float = 0.0) -> float:
        """Net accumulator energy [kWh]: E / η_drive − η_regen · E_regen (E_regen at the wheel)."""
        net = traction_energy_j / self.drive_efficiency - self.regen_efficiency * regen_wheel_energy_j
        return net / J_PER_KWH


EnergySource = Annotated[CombustionSource | ElectricSource, Field(discriminator="kind")]
