<!-- A glass (dielectric) sphere and a glass slab over a diffuse floor, before a back wall, with a
     diffuse ball behind the glass; relume's light plane goes above (plane=auto). -->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="8"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world">
            <lookat origin="0, 1.1, 3.3" target="0, 0.35, 0" up="0, 1, 0"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="320"/>
            <integer name="height" value="240"/>
        </film>
    </sensor>
    <bsdf type="dielectric" id="glass">
        <float name="int_ior" value="1.5"/>
        <float name="ext_ior" value="1.0"/>
    </bsdf>
    <shape type="rectangle">
        <transform name="to_world"><rotate x="1" angle="-90"/><scale value="1.3"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.7, 0.7, 0.7"/></bsdf>
    </shape>
    <shape type="rectangle">
        <transform name="to_world"><scale x="1.3" y="0.8" z="1"/><translate x="0" y="0.8" z="-1.3"/></transform>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.6, 0.55, 0.5"/></bsdf>
    </shape>
    <shape type="sphere">
        <point name="center" x="-0.3" y="0.4" z="0.2"/>
        <float name="radius" value="0.4"/>
        <ref id="glass"/>
    </shape>
    <shape type="cube">
        <transform name="to_world"><scale x="0.3" y="0.06" z="0.3"/><translate x="0.5" y="0.45" z="0.1"/></transform>
        <ref id="glass"/>
    </shape>
    <shape type="sphere">
        <point name="center" x="0.1" y="0.2" z="-0.7"/>
        <float name="radius" value="0.2"/>
        <bsdf type="diffuse"><rgb name="reflectance" value="0.75, 0.3, 0.2"/></bsdf>
    </shape>
    <emitter type="point">
        <point name="position" x="0" y="3" z="1"/>
        <rgb name="intensity" value="5, 5, 5"/>
    </emitter>
</scene>
