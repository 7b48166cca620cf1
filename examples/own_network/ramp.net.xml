<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,49.60" convBoundary="0.00,0.00,3000.00,49.60" origBoundary="0.00,-49.60,3000.00,0.00" projParameter="!"/>

    <edge id=":M1_0" function="internal">
        <lane id=":M1_0_0" index="0" speed="20.00" length="0.27" shape="959.89,37.40 960.15,37.40"/>
    </edge>
    <edge id=":main_n1_0" function="internal">
        <lane id=":main_n1_0_0" index="0" speed="24.55" length="3.00" shape="998.49,38.36 1001.49,38.40"/>
    </edge>
    <edge id=":main_n1_1" function="internal">
        <lane id=":main_n1_1_0" index="0" speed="29.10" length="3.00" shape="998.49,41.60 1001.49,41.60"/>
        <lane id=":main_n1_1_1" index="1" speed="29.10" length="3.00" shape="998.49,44.80 1001.49,44.80"/>
        <lane id=":main_n1_1_2" index="2" speed="29.10" length="3.00" shape="998.49,48.00 1001.49,48.00"/>
    </edge>
    <edge id=":main_n2_0" function="internal">
        <lane id=":main_n2_0_0" index="0" speed="29.10" length="8.00" shape="1196.00,41.60 1204.00,41.60"/>
        <lane id=":main_n2_0_1" index="1" speed="29.10" length="8.00" shape="1196.00,44.80 1204.00,44.80"/>
        <lane id=":main_n2_0_2" index="2" speed="29.10" length="8.00" shape="1196.00,48.00 1204.00,48.00"/>
    </edge>
    <edge id=":main_n3_0" function="internal">
        <lane id=":main_n3_0_0" index="0" speed="20.05" length="0.10" shape="1700.00,41.60 1700.00,41.60"/>
        <lane id=":main_n3_0_1" index="1" speed="20.05" length="0.10" shape="1700.00,44.80 1700.00,44.80"/>
        <lane id=":main_n3_0_2" index="2" speed="20.05" length="0.10" shape="1700.00,48.00 1700.00,48.00"/>
    </edge>
    <edge id=":main_n4_0" function="internal">
        <lane id=":main_n4_0_0" index="0" speed="20.05" length="0.10" shape="2300.00,41.60 2300.00,41.60"/>
        <lane id=":main_n4_0_1" index="1" speed="20.05" length="0.10" shape="2300.00,44.80 2300.00,44.80"/>
        <lane id=":main_n4_0_2" index="2" speed="20.05" length="0.10" shape="2300.00,48.00 2300.00,48.00"/>
    </edge>
    <edge id=":ramp_n1_0" function="internal">
        <lane id=":ramp_n1_0_0" index="0" speed="20.00" length="0.16" shape="910.00,37.39 910.05,37.40 910.08,37.40 910.11,37.40 910.16,37.40"/>
    </edge>

    <edge id="main_0" from="main_n0" to="main_n1" priority="3" length="1000.00">
        <lane id="main_0_0" index="0" speed="29.10" length="1000.00" shape="0.00,41.60 998.49,41.60"/>
        <lane id="main_0_1" index="1" speed="29.10" length="1000.00" shape="0.00,44.80 998.49,44.80"/>
        <lane id="main_0_2" index="2" speed="29.10" length="1000.00" shape="0.00,48.00 998.49,48.00"/>
    </edge>
    <edge id="main_1" from="main_n1" to="main_n2" priority="3" length="200.00">
        <lane id="main_1_0" index="0" speed="29.10" length="200.00" acceleration="1" shape="1001.49,38.40 1196.00,38.40"/>
        <lane id="main_1_1" index="1" speed="29.10" length="200.00" shape="1001.49,41.60 1196.00,41.60"/>
        <lane id="main_1_2" index="2" speed="29.10" length="200.00" shape="1001.49,44.80 1196.00,44.80"/>
        <lane id="main_1_3" index="3" speed="29.10" length="200.00" shape="1001.49,48.00 1196.00,48.00"/>
    </edge>
    <edge id="main_2" from="main_n2" to="main_n3" priority="3" length="500.00">
        <lane id="main_2_0" index="0" speed="29.10" length="500.00" shape="1204.00,41.60 1700.00,41.60"/>
        <lane id="main_2_1" index="1" speed="29.10" length="500.00" shape="1204.00,44.80 1700.00,44.80"/>
        <lane id="main_2_2" index="2" speed="29.10" length="500.00" shape="1204.00,48.00 1700.00,48.00"/>
    </edge>
    <edge id="main_3" from="main_n3" to="main_n4" priority="3" length="600.00">
        <lane id="main_3_0" index="0" speed="11.00" length="600.00" shape="1700.00,41.60 2300.00,41.60"/>
        <lane id="main_3_1" index="1" speed="11.00" length="600.00" shape="1700.00,44.80 2300.00,44.80"/>
        <lane id="main_3_2" index="2" speed="11.00" length="600.00" shape="1700.00,48.00 2300.00,48.00"/>
    </edge>
    <edge id="main_4" from="main_n4" to="main_n5" priority="3" length="700.00">
        <lane id="main_4_0" index="0" speed="29.10" length="700.00" shape="2300.00,41.60 3000.00,41.60"/>
        <lane id="main_4_1" index="1" speed="29.10" length="700.00" shape="2300.00,44.80 3000.00,44.80"/>
        <lane id="main_4_2" index="2" speed="29.10" length="700.00" shape="2300.00,48.00 3000.00,48.00"/>
    </edge>
    <edge id="ramp_in" from="ramp_n0" to="ramp_n1" priority="1" length="400.00">
        <lane id="ramp_in_0" index="0" speed="20.00" length="400.00" shape="510.16,-1.59 910.00,37.39"/>
    </edge>
    <edge id="ramp_merge" from="M1" to="main_n1" priority="1" length="40.00" shape="960.00,39.00 1000.00,40.00">
        <lane id="ramp_merge_0" index="0" speed="20.00" length="40.00" shape="960.15,37.40 998.49,38.36"/>
    </edge>
    <edge id="ramp_meter" from="ramp_n1" to="M1" priority="1" length="50.00">
        <lane id="ramp_meter_0" index="0" speed="20.00" length="50.00" shape="910.16,37.40 959.89,37.40"/>
    </edge>

    <tlLogic id="M1" type="static" programID="0" offset="0">
        <phase duration="80" state="G"/>
        <phase duration="5"  state="y"/>
        <phase duration="5"  state="r"/>
    </tlLogic>

    <junction id="M1" type="traffic_light" x="960.00" y="39.00" incLanes="ramp_meter_0" intLanes=":M1_0_0" shape="960.11,39.00 960.19,35.80 959.89,35.80 959.89,39.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>
    <junction id="main_n0" type="dead_end" x="0.00" y="49.60" incLanes="" intLanes="" shape="0.00,49.60 0.00,40.00"/>
    <junction id="main_n1" type="priority" x="1000.00" y="49.60" incLanes="ramp_merge_0 main_0_0 main_0_1 main_0_2" intLanes=":main_n1_0_0 :main_n1_1_0 :main_n1_1_1 :main_n1_1_2" shape="1001.49,49.60 1001.49,36.80 998.49,36.76 998.49,49.60">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="main_n2" type="priority" x="1200.00" y="49.60" incLanes="main_1_0 main_1_1 main_1_2 main_1_3" intLanes=":main_n2_0_0 :main_n2_0_1 :main_n2_0_2" shape="1204.00,49.60 1204.00,40.00 1200.97,39.17 1199.03,37.63 1197.79,37.04 1196.00,36.80 1196.00,49.60">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="main_n3" type="priority" x="1700.00" y="49.60" incLanes="main_2_0 main_2_1 main_2_2" intLanes=":main_n3_0_0 :main_n3_0_1 :main_n3_0_2" shape="1700.00,49.60 1700.00,40.00 1700.00,49.60">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="main_n4" type="priority" x="2300.00" y="49.60" incLanes="main_3_0 main_3_1 main_3_2" intLanes=":main_n4_0_0 :main_n4_0_1 :main_n4_0_2" shape="2300.00,49.60 2300.00,40.00 2300.00,49.60">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="main_n5" type="dead_end" x="3000.00" y="49.60" incLanes="main_4_0 main_4_1 main_4_2" intLanes="" shape="3000.00,40.00 3000.00,49.60"/>
    <junction id="ramp_n0" type="dead_end" x="510.00" y="0.00" incLanes="" intLanes="" shape="510.00,0.00 510.31,-3.18"/>
    <junction id="ramp_n1" type="priority" x="910.00" y="39.00" incLanes="ramp_in_0" intLanes=":ramp_n1_0_0" shape="910.16,39.00 910.16,35.80 909.85,38.98 910.00,39.00">
        <request index="0" response="0" foes="0" cont="0"/>
    </junction>

    <connection from="main_0" to="main_1" fromLane="0" toLane="1" via=":main_n1_1_0" dir="s" state="M"/>
    <connection from="main_0" to="main_1" fromLane="1" toLane="2" via=":main_n1_1_1" dir="s" state="M"/>
    <connection from="main_0" to="main_1" fromLane="2" toLane="3" via=":main_n1_1_2" dir="s" state="M"/>
    <connection from="main_1" to="main_2" fromLane="1" toLane="0" via=":main_n2_0_0" dir="s" state="M"/>
    <connection from="main_1" to="main_2" fromLane="2" toLane="1" via=":main_n2_0_1" dir="s" state="M"/>
    <connection from="main_1" to="main_2" fromLane="3" toLane="2" via=":main_n2_0_2" dir="s" state="M"/>
    <connection from="main_2" to="main_3" fromLane="0" toLane="0" via=":main_n3_0_0" dir="s" state="M"/>
    <connection from="main_2" to="main_3" fromLane="1" toLane="1" via=":main_n3_0_1" dir="s" state="M"/>
    <connection from="main_2" to="main_3" fromLane="2" toLane="2" via=":main_n3_0_2" dir="s" state="M"/>
    <connection from="main_3" to="main_4" fromLane="0" toLane="0" via=":main_n4_0_0" dir="s" state="M"/>
    <connection from="main_3" to="main_4" fromLane="1" toLane="1" via=":main_n4_0_1" dir="s" state="M"/>
    <connection from="main_3" to="main_4" fromLane="2" toLane="2" via=":main_n4_0_2" dir="s" state="M"/>
    <connection from="ramp_in" to="ramp_meter" fromLane="0" toLane="0" via=":ramp_n1_0_0" dir="s" state="M"/>
    <connection from="ramp_merge" to="main_1" fromLane="0" toLane="0" via=":main_n1_0_0" dir="s" state="M"/>
    <connection from="ramp_meter" to="ramp_merge" fromLane="0" toLane="0" via=":M1_0_0" tl="M1" linkIndex="0" dir="s" state="O"/>

    <connection from=":M1_0" to="ramp_merge" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":main_n1_0" to="main_1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":main_n1_1" to="main_1" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":main_n1_1" to="main_1" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":main_n1_1" to="main_1" fromLane="2" toLane="3" dir="s" state="M"/>
    <connection from=":main_n2_0" to="main_2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":main_n2_0" to="main_2" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":main_n2_0" to="main_2" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":main_n3_0" to="main_3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":main_n3_0" to="main_3" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":main_n3_0" to="main_3" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":main_n4_0" to="main_4" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":main_n4_0" to="main_4" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":main_n4_0" to="main_4" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":ramp_n1_0" to="ramp_meter" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
