SetFactory("OpenCASCADE");
Sphere(1) = {-1, 0, 0, 0.6};
Sphere(2) = {1, 0, 0, 0.6};
Cylinder(3) = {-1, 0, 0, 2, 0, 0, 0.15};
BooleanUnion{ Volume{1}; Delete; }{ Volume{2}; Volume{3}; Delete; }
Mesh.CharacteristicLengthMax = 0.08;
