package Levers "Index-3 lever drivetrains (simple planetary, Ravigneaux) written as a Modelica user writes them: start values on some speeds, no fixed"
  connector Flange "a rotational flange"
    Real phi "angle";
    flow Real tau "cut torque";
  end Flange;
  model Inertia "a rigid rotor between two flanges"
    parameter Real J = 1;
    Flange flange_a;
    Flange flange_b;
    Real phi;
    Real w;
  equation
    phi = flange_a.phi;
    phi = flange_b.phi;
    der(phi) = w;
    J*der(w) = flange_a.tau + flange_b.tau;
  end Inertia;
  model Planetary "an ideal simple planetary gear: a three-node lever"
    parameter Real ratio = 2.6 "ring teeth / sun teeth";
    Flange sun;
    Flange carrier;
    Flange ring;
  equation
    (1 + ratio)*carrier.phi = sun.phi + ratio*ring.phi;
    ring.tau = ratio*sun.tau;
    carrier.tau = -(1 + ratio)*sun.tau;
  end Planetary;
  model Ravigneaux "an ideal Ravigneaux gear set: a four-node lever (Willis relations of the two suns)"
    parameter Real i1 = -3.179 "lever ratio of sun 1";
    parameter Real i2 = 2.342 "lever ratio of sun 2";
    Flange sun1;
    Flange sun2;
    Flange carrier;
    Flange ring;
  equation
    sun1.phi = i1*ring.phi + (1 - i1)*carrier.phi;
    sun2.phi = i2*ring.phi + (1 - i2)*carrier.phi;
    ring.tau + i1*sun1.tau + i2*sun2.tau = 0;
    carrier.tau + (1 - i1)*sun1.tau + (1 - i2)*sun2.tau = 0;
  end Ravigneaux;
  model Fixed "the housing"
    parameter Real phi0 = 0;
    Flange flange;
  equation
    flange.phi = phi0;
  end Fixed;
  model SpringDamper "a torsional spring and damper in parallel"
    parameter Real c = 1000;
    parameter Real d = 5;
    Flange flange_a;
    Flange flange_b;
    Real phi_rel(start = 0);
    Real w_rel;
    Real tau;
  equation
    phi_rel = flange_b.phi - flange_a.phi;
    w_rel = der(phi_rel);
    tau = c*phi_rel + d*w_rel;
    flange_b.tau = tau;
    flange_a.tau = -tau;
  end SpringDamper;
  model Torque "a torque source driven by its input"
    input Real tau;
    Flange flange;
  equation
    flange.tau = -tau;
  end Torque;
  model LinearLoss "a viscous loss to the housing"
    parameter Real d = 0.1;
    Flange flange;
  equation
    flange.tau = d*der(flange.phi);
  end LinearLoss;
  model Brake "a friction brake to the housing, Coulomb friction regularised below w_small"
    parameter Real mu = 0.3;
    parameter Real w_small = 0.5;
    input Real fn "normal force";
    Flange flange;
    Real w;
  equation
    w = der(flange.phi);
    flange.tau = mu*fn*tanh(w/w_small);
  end Brake;
  block SampledPI "a PI controller sampled every Ts (forward Euler integral)"
    parameter Real k = 1;
    parameter Real Ti = 0.1;
    parameter Real Ts = 0.01;
    input Real u_s "set point";
    input Real u_m "measurement";
    output Real y(start = 0);
    discrete Real e(start = 0);
    discrete Real x(start = 0) "integral state";
  equation
    when sample(0, Ts) then
      e = u_s - u_m;
      x = pre(x) + Ts/Ti*e;
      y = k*(e + x);
    end when;
  end SampledPI;

  model PlanetaryStartsOnAll "an inertia on each node of a simple planetary, consistent starts on every speed"
    Planetary pg(ratio = 2.6);
    Inertia sun(J = 0.05, w(start = -16));
    Inertia carrier(J = 0.4, w(start = 10));
    Inertia ring(J = 0.2, w(start = 20));
    Torque tS(tau = 2);
    Torque tC(tau = 5);
    LinearLoss loss(d = 0.3);
  equation
    connect(sun.flange_b, pg.sun);
    connect(carrier.flange_b, pg.carrier);
    connect(ring.flange_a, pg.ring);
    connect(tS.flange, sun.flange_a);
    connect(tC.flange, carrier.flange_a);
    connect(loss.flange, ring.flange_b);
  end PlanetaryStartsOnAll;

  model PlanetaryStartsOnTwo "a simple planetary with starts on the carrier and the ring only: the sun follows from the lever"
    Planetary pg(ratio = 2.6);
    Inertia sun(J = 0.05);
    Inertia carrier(J = 0.4, phi(start = 0.2), w(start = 10));
    Inertia ring(J = 0.2, phi(start = -0.1), w(start = 20));
    Torque tS(tau = 2*sin(3*time));
    Torque tC(tau = 5);
    LinearLoss loss(d = 0.3);
  equation
    connect(sun.flange_b, pg.sun);
    connect(carrier.flange_b, pg.carrier);
    connect(ring.flange_a, pg.ring);
    connect(tS.flange, sun.flange_a);
    connect(tC.flange, carrier.flange_a);
    connect(loss.flange, ring.flange_b);
  end PlanetaryStartsOnTwo;

  model PlanetaryEngineShaft "a power-split drivetrain: engine behind a torsional damper on the carrier, MG1 on the sun, the vehicle behind a shaft on the ring"
    Planetary pg(ratio = 2.6);
    Inertia engine(J = 0.2, w(start = 10));
    Inertia mg1(J = 0.05, w(start = -16));
    Inertia carrier(J = 0.02, w(start = 10));
    Inertia ring(J = 0.05, w(start = 20));
    Inertia vehicle(J = 4, w(start = 20));
    SpringDamper damper(c = 618, d = 10);
    SpringDamper shaft(c = 2864, d = 15);
    Torque tE(tau = 40);
    Torque tMG1(tau = -8);
    LinearLoss road(d = 1.2);
  equation
    connect(tE.flange, engine.flange_a);
    connect(engine.flange_b, damper.flange_a);
    connect(damper.flange_b, carrier.flange_a);
    connect(carrier.flange_b, pg.carrier);
    connect(tMG1.flange, mg1.flange_a);
    connect(mg1.flange_b, pg.sun);
    connect(pg.ring, ring.flange_a);
    connect(ring.flange_b, shaft.flange_a);
    connect(shaft.flange_b, vehicle.flange_a);
    connect(vehicle.flange_b, road.flange);
  end PlanetaryEngineShaft;

  model RavigneauxStartsOnTwo "a Ravigneaux lever with an inertia on each node, starts on the carrier and the ring only"
    Ravigneaux lever;
    Inertia mg1(J = 0.05);
    Inertia mg2(J = 0.07);
    Inertia carrier(J = 0.3, w(start = 20));
    Inertia ring(J = 0.5, w(start = 30));
    Torque t1(tau = 19.3);
    Torque t2(tau = 60 + 20*sin(2*3.14159265358979*4*time));
    LinearLoss loss(d = 2);
  equation
    connect(mg1.flange_b, lever.sun1);
    connect(mg2.flange_b, lever.sun2);
    connect(carrier.flange_b, lever.carrier);
    connect(lever.ring, ring.flange_a);
    connect(t1.flange, mg1.flange_a);
    connect(t2.flange, mg2.flange_a);
    connect(loss.flange, ring.flange_b);
  end RavigneauxStartsOnTwo;

  model RavigneauxEngineShaft "the Ravigneaux drivetrain: engine behind a damper on the carrier, the vehicle behind a shaft on the ring, both motors on the suns"
    Ravigneaux lever;
    Inertia mg1(J = 0.05);
    Inertia mg2(J = 0.07);
    Inertia carrier(J = 0.02, w(start = 20));
    Inertia ring(J = 0.05, w(start = 30));
    Inertia engine(J = 0.2, w(start = 20));
    Inertia vehicle(J = 4, w(start = 30));
    SpringDamper damper(c = 618, d = 10);
    SpringDamper shaft(c = 2864, d = 15);
    Torque t1(tau = 19.3);
    Torque t2(tau = 60 + 20*sin(2*3.14159265358979*4*time));
    Torque road(tau = -80);
  equation
    connect(mg1.flange_b, lever.sun1);
    connect(mg2.flange_b, lever.sun2);
    connect(carrier.flange_b, lever.carrier);
    connect(lever.ring, ring.flange_a);
    connect(engine.flange_b, damper.flange_a);
    connect(damper.flange_b, carrier.flange_a);
    connect(ring.flange_b, shaft.flange_a);
    connect(shaft.flange_b, vehicle.flange_a);
    connect(t1.flange, mg1.flange_a);
    connect(t2.flange, mg2.flange_a);
    connect(road.flange, vehicle.flange_b);
  end RavigneauxEngineShaft;

  model PlanetaryRingBrake "a friction brake closing on the ring of a simple planetary (normal force rising with time)"
    Planetary pg(ratio = 2.6);
    Inertia sun(J = 0.05, w(start = -20));
    Inertia carrier(J = 0.4, w(start = 5));
    Inertia ring(J = 0.2, w(start = 14.6153846153846));
    Torque tC(tau = 3);
    Brake brake(mu = 0.3, w_small = 0.5, fn = 400*time);
  equation
    connect(sun.flange_b, pg.sun);
    connect(tC.flange, carrier.flange_a);
    connect(carrier.flange_b, pg.carrier);
    connect(pg.ring, ring.flange_a);
    connect(ring.flange_b, brake.flange);
  end PlanetaryRingBrake;

  model PlanetarySampledPI "MG1 on the sun holds the engine (carrier) speed at 15 rad/s through a PI sampled every 10 ms"
    Planetary pg(ratio = 2.6);
    Inertia mg1(J = 0.05, w(start = 4.8));
    Inertia engine(J = 0.25, w(start = 10));
    Inertia ring(J = 1.5, w(start = 12));
    SampledPI pi(k = 0.8, Ti = 0.05, Ts = 0.01, u_s = 15, u_m = engine.w);
    Torque tE(tau = 20);
    Torque tMG1(tau = pi.y);
    LinearLoss road(d = 0.5);
  equation
    connect(tMG1.flange, mg1.flange_a);
    connect(mg1.flange_b, pg.sun);
    connect(tE.flange, engine.flange_a);
    connect(engine.flange_b, pg.carrier);
    connect(pg.ring, ring.flange_a);
    connect(ring.flange_b, road.flange);
  end PlanetarySampledPI;

  model RavigneauxBrakePI "a Ravigneaux lever: a brake closing on sun 1, MG2 on sun 2 holding the ring at 25 rad/s through a sampled PI"
    Ravigneaux lever;
    Inertia mg1(J = 0.05);
    Inertia mg2(J = 0.07);
    Inertia carrier(J = 0.3, w(start = 20));
    Inertia ring(J = 0.5, w(start = 30));
    Brake brake(mu = 0.3, w_small = 2, fn = 50*time);
    SampledPI pi(k = 2, Ti = 0.2, Ts = 0.02, u_s = 25, u_m = ring.w);
    Torque t2(tau = pi.y);
    LinearLoss loss(d = 1);
  equation
    connect(brake.flange, mg1.flange_a);
    connect(mg1.flange_b, lever.sun1);
    connect(t2.flange, mg2.flange_a);
    connect(mg2.flange_b, lever.sun2);
    connect(carrier.flange_b, lever.carrier);
    connect(lever.ring, ring.flange_a);
    connect(ring.flange_b, loss.flange);
  end RavigneauxBrakePI;

  model CompoundPlanetary "two simple planetaries: the ring of the first drives the carrier of the second, whose ring is held by the housing (a reduction gear for MG2)"
    Planetary pg1(ratio = 2.6);
    Planetary pg2(ratio = 2.3);
    Fixed housing;
    Inertia mg1(J = 0.05, w(start = -3.6));
    Inertia engine(J = 0.25, w(start = 12));
    Inertia drive(J = 2, w(start = 18));
    Inertia mg2(J = 0.08, w(start = 59.4));
    Torque tE(tau = 30);
    Torque tMG1(tau = -5);
    Torque tMG2(tau = 4);
    LinearLoss road(d = 0.8);
  equation
    connect(tMG1.flange, mg1.flange_a);
    connect(mg1.flange_b, pg1.sun);
    connect(tE.flange, engine.flange_a);
    connect(engine.flange_b, pg1.carrier);
    connect(pg1.ring, drive.flange_a);
    connect(drive.flange_a, pg2.carrier);
    connect(drive.flange_b, road.flange);
    connect(tMG2.flange, mg2.flange_a);
    connect(mg2.flange_b, pg2.sun);
    connect(pg2.ring, housing.flange);
  end CompoundPlanetary;
end Levers;
