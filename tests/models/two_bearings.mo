model TwoBearings "two Coulomb frictions on one inertia: both stuck at the start and again after each slide"
  Modelica.Mechanics.Rotational.Components.Inertia inertia(J = 2, phi(start = 0, fixed = true), w(start = 0, fixed = true));
  Modelica.Mechanics.Rotational.Components.BearingFriction f1(tau_pos = [0, 1]);
  Modelica.Mechanics.Rotational.Components.BearingFriction f2(tau_pos = [0, 2]);
  Modelica.Mechanics.Rotational.Sources.Torque torque;
  Modelica.Blocks.Sources.Sine sine(amplitude = 5, f = 0.5);
equation
  connect(sine.y, torque.tau);
  connect(torque.flange, f1.flange_a);
  connect(f1.flange_b, inertia.flange_a);
  connect(inertia.flange_b, f2.flange_a);
end TwoBearings;
