"""Cut-surface deviation from the plane y = Y of binary VTUs written by `incise cut --out`.

Usage: python3 volume_cut_deviation.py Y FILE.vtu...  (no numpy; the mean edge is over the distinct
edges of the first uncut tets, up to 300,000 edges)."""
import re, base64, struct, sys, array, math
def arrays(path):
    s=open(path).read()
    out={}
    for m in re.finditer(r'<DataArray ([^>]*)>([^<]*)</DataArray>', s):
        attrs=m.group(1); txt=m.group(2).strip()
        name=re.search(r'Name="([^"]*)"',attrs); name=name.group(1) if name else 'points'
        typ=re.search(r'type="([^"]*)"',attrs).group(1)
        n=struct.unpack('>Q',base64.b64decode(txt[:12])[:8])[0]
        try:
            data=base64.b64decode(txt[12:])
            if len(data)<n: raise ValueError
        except Exception:
            data=base64.b64decode(txt)[8:]
        code={'Float32':'f','UInt64':'Q','UInt8':'B'}[typ]
        arr=array.array(code); arr.frombytes(data[:n])
        if code!='B': arr.byteswap()
        out[name]=arr
    return out
Y = float(sys.argv[1])
for path in sys.argv[2:]:
    a=arrays(path)
    P=a['points']; off=a['offsets']; con=a['connectivity']; typ=a['types']; cut=a['cut_surface']; created=a['created_by_cut']
    nodes=set(); area=0.0; ntri=0; edges=set()
    prev=0
    for i in range(len(typ)):
        o=off[i]; c=con[prev:o]; prev=o
        if typ[i]==5 and cut[i]:
            ntri+=1; nodes.update(c)
            p=[(P[3*k],P[3*k+1],P[3*k+2]) for k in c]
            u=[p[1][j]-p[0][j] for j in range(3)]; v=[p[2][j]-p[0][j] for j in range(3)]
            x=(u[1]*v[2]-u[2]*v[1],u[2]*v[0]-u[0]*v[2],u[0]*v[1]-u[1]*v[0]); area+=0.5*math.sqrt(sum(t*t for t in x))
        elif typ[i]==10 and not created[i] and len(edges)<300000:
            for (x,y) in ((0,1),(0,2),(0,3),(1,2),(1,3),(2,3)):
                edges.add((min(c[x],c[y]),max(c[x],c[y])))
    dev=max(abs(P[3*k+1]-Y) for k in nodes)
    me=sum(math.dist((P[3*x],P[3*x+1],P[3*x+2]),(P[3*y],P[3*y+1],P[3*y+2])) for x,y in edges)/len(edges)
    print(f"{path}: cut tris {ntri} max dev {dev:.4f} mm mean edge {me:.3f} mm dev/edge {dev/me:.4f} area {area:.0f}", flush=True)
