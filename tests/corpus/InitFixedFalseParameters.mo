model InitFixedFalseParameters "Integer and Boolean parameters with fixed = false: computed by the initial equations"
  parameter Real x0 = 2.6;
  parameter Integer n(fixed = false, start = 1) "the rate, from the initial state";
  parameter Boolean decay(fixed = false) "whether the state decays";
  parameter Integer m = 2*n;
  parameter Real q = 0.5*m;
  Real x(start = x0, fixed = true);
  Real y;
initial equation
  n = integer(2*x);
  decay = x > 2;
equation
  der(x) = if decay then -n*x else x;
  y = q*x;
end InitFixedFalseParameters;
