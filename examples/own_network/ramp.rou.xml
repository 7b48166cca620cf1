<?xml version="1.0" encoding="UTF-8"?>
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <vType id="car" vClass="passenger" lcAssertive="2"/>
    <flow id="main" type="car" begin="0" end="2160" period="exp(1.083333)" from="main_0" to="main_4" departLane="best" departSpeed="max"/>
    <flow id="ramp" type="car" begin="0" end="2160" period="exp(0.388889)" from="ramp_in" to="main_4" departLane="best" departSpeed="avg"/>
</routes>
