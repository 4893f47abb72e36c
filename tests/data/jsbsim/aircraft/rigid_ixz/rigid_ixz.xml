<?xml version="1.0"?>
<!-- Rigid body for the N = 1 comparison of sitl.models.multibody (tests/test_jsbsim_single.py): 409 kg,
     Ixx 12000, Iyy 2200, Izz 14000 kg m^2 and the product of inertia Ixz = int x z dm = +1500 kg m^2,
     CG at the structural origin. No aerodynamics, no propulsion, no ground contacts: the only loads
     are gravity and the body-axis force and moment of <external_reactions>, whose components
     tests/jsbsim_rigid_body.py writes every frame: external_reactions/force/{x,y,z} (lbf, with
     magnitude 1) and external_reactions/moment/{l,m,n} (lbf ft, with magnitude-lbsft 1). -->
<fdm_config name="rigid_ixz" version="2.0" release="BETA">
  <fileheader>
    <author>mba-sitl tests</author>
    <description>Rigid body with external body-axis loads only</description>
  </fileheader>

  <metrics>
    <wingarea unit="FT2"> 1 </wingarea>
    <wingspan unit="FT"> 1 </wingspan>
    <chord unit="FT"> 1 </chord>
    <location name="AERORP" unit="IN"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="IN"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="VRP" unit="IN"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <!-- 12000, 2200, 14000 kg m^2 (JSBSim's own KG*M2 conversion factor is off by 9e-5) -->
    <ixx unit="SLUG*FT2"> 8850.745791327186 </ixx>
    <iyy unit="SLUG*FT2"> 1622.6367284099842 </iyy>
    <izz unit="SLUG*FT2"> 10325.870089881717 </izz>
    <!-- JSBSim's ixz (default negated_crossproduct_inertia="true") is the inertia-tensor element
         J_xz = -int x z dm of the body axes: -1500 kg m^2 here. -->
    <ixz unit="SLUG*FT2"> -1106.3432239158983 </ixz>
    <emptywt unit="KG"> 409 </emptywt>
    <location name="CG" unit="IN"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions/>
  <propulsion/>

  <external_reactions>
    <force name="force" frame="BODY">
      <location unit="IN"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </force>
    <moment name="moment" frame="BODY">
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </moment>
  </external_reactions>

  <aerodynamics/>
</fdm_config>
